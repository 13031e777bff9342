"""What the controller steers by: the model's linearisation at a target, with its fallbacks, and the hover.

``linearisation`` gives [A | B | f*] at x* = [s*, a*] (paper §III-C): the nominal model's before
a GP is fitted, the GP's f* with the nominal derivatives when the learned ones are implausible,
the nominal f* when the GP's prediction is not finite.
"""
from collections import Counter

import numpy as np

from blimp_learning.online.config import LearnerConfig


def plausible(A: np.ndarray, B: np.ndarray, B0: np.ndarray, max_radius: float = 1.5) -> bool:
    """Whether learned derivatives are fit to steer by.

    Finite, every nonzero entry of the nominal B0 matched in sign by B, and a spectral radius of A
    at most ``max_radius`` per step.
    """
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        return False
    nz = B0 != 0
    if np.any(np.sign(B[nz]) != np.sign(B0[nz])):
        return False
    return float(np.max(np.abs(np.linalg.eigvals(A)))) <= max_radius


def linearisation(model, fitted: bool, config: LearnerConfig, s_star: np.ndarray, a_star: np.ndarray,
                  counts: Counter) -> tuple:
    """(A (n, n), B (n, m), f* (n,)) of the published model at x* = [s*, a*]; fallbacks counted."""
    A0, B0 = config.prior()
    if not fitted:
        return A0, B0, config.nominal(s_star, a_star)
    try:
        A, B, f = model.linearize(s_star, a_star)
    except Exception:  # noqa: BLE001 -- the nominal model below is always usable
        A, B, f = np.full_like(A0, np.nan), np.full_like(B0, np.nan), np.full(len(s_star), np.nan)
    if not np.all(np.isfinite(f)):
        counts['prediction_fallback'] += 1
        f = config.nominal(s_star, a_star)
    if not plausible(A, B, B0):
        # A few points can give the GP's derivatives the wrong sign (measured: K flipped and
        # the blimp flew to 12 m): steer with the nominal derivatives, keep the GP's f*.
        counts['jacobian_fallback'] += 1
        A, B = A0, B0
    return np.asarray(A), np.asarray(B), np.ravel(f)


def hover(model, fitted: bool, config: LearnerConfig, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """X = [s_c, trim]: the centre of the box's states and the action the model holds it with.

    Published once no target is asked for: without it a converged or capped learner went silent,
    the soak's controller then fell back to the safe command (8209 of 28800 states) and the blimp
    drifted out of the box.
    """
    n = lo.size - config.n_actions
    s_c = (lo[:n] + hi[:n]) / 2
    a = np.linspace(lo[n:], hi[n:], 201)
    S = np.repeat(s_c[None], len(a), axis=0)
    mean = model.predict(S, a)[0] if fitted else config.nominal(S, a)
    return np.concatenate([s_c, a[int(np.argmin(np.sum((mean - s_c) ** 2, axis=1)))]])
