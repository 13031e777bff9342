"""The stopping envelope: the heave states from which the blimp can still stop inside the box.

Braking at β [m/s²] from speed ḣ toward a wall at distance d stops in ḣ² / (2 β), so the states
that can stop are ḣ ≤ g(d) = √(2 β d) toward the ceiling (d = h_hi − h) and −ḣ ≤ √(2 β d) toward
the floor (d = h − h_lo). g is concave, so the set is convex: the MPC bounds its planned states by
the tangents of g at the distances ``TANGENTS`` (linear rows ±ḣ ± c h ≤ b), an outer
approximation exact at those distances (between them at most 4.2 % more speed, for any β).
β is the learner's published ``braking`` (``online.viable.braking``): the same pessimistic model
the learner's viable targets are judged by.
"""
from typing import Optional, Sequence, Tuple

import numpy as np

#: Distances [m] to a wall at which g is drawn by its tangents (5 rows per wall and step: 8
#: allowed 1.8 % more speed at most, 5 allow 4.2 %, in 37 % fewer rows of the QP).
TANGENTS = np.geomspace(0.02, 2.0, 5)
MIN_BRAKING = 1e-3   # [m/s²] a β at or below it (a blimp that cannot brake) allows no speed


def tangent_rows(beta: Optional[float], edge: float) -> Tuple[np.ndarray, np.ndarray]:
    """(c, b) of the rows ḣ + c·h ≤ b toward a wall ``edge`` (in the wall's own sign convention).

    The tangent of g(d) = √(2 β d) at d_j: ḣ ≤ g_j/2 + c_j (edge − h), c_j = β / g_j. None: no
    envelope (c = 0, b = ∞).
    """
    if beta is None:
        return np.zeros(TANGENTS.size), np.full(TANGENTS.size, np.inf)
    beta = max(float(beta), MIN_BRAKING)
    g = np.sqrt(2.0 * beta * TANGENTS)
    c = beta / g
    return c, g / 2 + c * edge


def stoppable(s, braking: Optional[Sequence[float]], h_lo: float, h_hi: float):
    """Whether s = [h, ḣ] lies in [h_lo, h_hi] and in the envelope of ``braking`` (ceiling, floor).

    A bool, or for the rows of S (n, 2) a mask (n,).
    """
    S = np.asarray(s, dtype=float)
    h, v = S[..., 0], S[..., 1]
    ok = (h >= h_lo) & (h <= h_hi)
    if braking is not None:
        beta = np.maximum(np.where(v > 0, braking[0], braking[1]), MIN_BRAKING)
        ok &= v * v <= 2.0 * beta * np.where(v > 0, h_hi - h, h - h_lo)
    return bool(ok) if S.ndim == 1 else ok
