"""What the controller steers by: the model's linearisation at a target, with its fallbacks, and the hover.

``linearisation`` gives [A | B | f*] at x* = [s*, a*] (paper §III-C): the nominal model's before
a GP is fitted, the GP's f* with the nominal derivatives when the learned ones are implausible,
the nominal f* when the GP's prediction is not finite.
"""
from collections import Counter

import numpy as np

from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.reports import Publication
from blimp_learning.online.viable import braking, published_predict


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


def publication(model_seq: int, model, fitted: bool, config: LearnerConfig, x: np.ndarray, lo: np.ndarray,
                hi: np.ndarray, counts: Counter) -> Publication:
    """What is published for target x = [s*, a*]: the linearisation there and the action's ends."""
    n = len(lo) - config.n_actions
    s_star, a_star = x[:n].copy(), x[n:].copy()
    A, B, f = linearisation(model, fitted, config, s_star, a_star, counts)
    f_ends, braking = action_ends(model, fitted, config, s_star, lo, hi)
    return Publication(model_seq, s_star, a_star, A, B, f, f_ends, braking)


def model_predict(model, fitted: bool, config: LearnerConfig):
    """``predict(S, A) -> (mean, var)`` of the published model, or of the nominal one unfitted."""
    if fitted:
        return published_predict(model)

    def nominal(S, A):
        return config.nominal(S, A), np.zeros((len(S), S.shape[1]))
    return nominal


def action_ends(model, fitted: bool, config: LearnerConfig, s_star: np.ndarray, lo: np.ndarray,
                hi: np.ndarray) -> tuple:
    """(f_ends (2, 2), braking (2,)) published beside [A | B | f*] for the heave loop, else (None, None).

    f_ends: the published mean s' at (s*, a_min) and (s*, a_max), the MPC's secants. A GP's
    tangent B at a* can be far off its secants (measured: 0.0032 at a* = 0.93, where the model's
    ḣ' changed by 0.04 per unit of a over [−1, 1]), so the MPC plans by the ends. Means, not the
    weaker pushes: KAPPA σ taken off each end turned a secant's sign (measured, 132 contacts in
    300 s). braking: ``viable.braking`` at the box's h edges (the MPC's stopping envelope),
    pessimistic.
    """
    if len(s_star) != 2 or config.n_actions != 1:
        return None, None
    predict = model_predict(model, fitted, config)
    a_ends = np.array([[lo[2]], [hi[2]]])
    f_ends = predict(np.repeat(np.asarray(s_star, dtype=float)[None], 2, axis=0), a_ends)[0]
    return f_ends, braking(predict, float(lo[0]), float(hi[0]), float(lo[2]), float(hi[2]), config.dt)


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
