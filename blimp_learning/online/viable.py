"""Targets the blimp can reach and stop from inside the box (docs/architecture.md §6).

A target x* = [h*, ḣ*, a*] of a [position, velocity] state is viable when, by a pessimistic
model of the blimp,

1. the run-up fits behind it: accelerating at full thrust from rest to ḣ* takes the distance
   ḣ*² / (2 α), and h* − sign(ḣ*)·ḣ*² / (2 α) lies in the box; α is the acceleration toward ḣ*
   at the target's speed, where drag (as far as it is learned) takes most of the thrust;
2. the blimp stops inside the box after it: the transition asked for, a* at s*, ends at the
   model's s' = [h', ḣ'] (KAPPA standard deviations further in the direction of motion), then
   full thrust against the motion, h' + sign(ḣ')·ḣ'² / (2 β) in the box; β is the braking
   deceleration at rest, where drag no longer helps. A target at speed with a* pushing on
   ends faster than it started: measured in the numpy loop (MPC, realistic preset), a test
   from ḣ* instead let 'reached' targets at 0.7 m carry the blimp to the ceiling;
3. s* and that s' lie in the MPC's stopping envelope (``control.envelope.stoppable`` with the
   ``braking`` the learner publishes, β at the walls): the MPC bounds every planned state by
   it, so it never arrives at a target outside it, and withholds a* when s' leaves it
   (measured, MPC, realistic, 2 seeds: 23 of 59 targets asked were ḣ* ≈ 0.45 m/s near h = 0,
   beyond the envelope's 0.42 m/s; the MPC hovered until the timeout).

α and β are the published model's change of ḣ over one period at a = ±1 (``weakest``: the
weaker of the guarded and the full-GP mean, less KAPPA standard deviations of the GP residual),
per second. So the weaker direction's authority, the learned asymmetry and the drag count only as
far as the model has learned them; before a GP is fitted the nominal model (prior_A, prior_B)
gives them. Where α or β is not positive (a speed beyond what the thrust holds against drag, or
a blimp that cannot brake) nothing at speed is viable. ``braking`` gives β at the box's ceiling
and floor, which the learner publishes with its Jacobians for the MPC's stopping envelope.
"""
from typing import Callable

import numpy as np

from blimp_learning.control.envelope import stoppable

KAPPA = 2.0   # standard deviations of the model's prediction taken off its authority


def weakest(predict: Callable, S: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The model's s' at (S, A) (n, 2), moved KAPPA σ against the push of A (sign(a)).

    ``predict`` may carry an ``alternative`` mean (``published_predict``: the model with its full
    GP residual); the weaker of the two pushes counts. So where the guard still keeps the nominal
    model, a weakness the GP has learned (the reverse thrust) is not ignored.
    """
    push = np.where(A[:, 0] >= 0, 1.0, -1.0)[:, None]
    mean, var = predict(S, A)
    alternative = getattr(predict, 'alternative', None)
    if alternative is not None:
        mean = push * np.minimum(push * mean, push * alternative(S, A))
    return mean - push * KAPPA * np.sqrt(np.maximum(var, 0.0))


def authority(predict: Callable, h: np.ndarray, hdot: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Pessimistic acceleration sign(a)·(ḣ' − ḣ)/dt at (h, ḣ, a), ḣ' of ``weakest`` (n,)."""
    a = np.asarray(a, dtype=float)
    s1 = weakest(predict, np.column_stack([h, hdot]), a.reshape(-1, 1))
    return np.sign(a) * (s1[:, 1] - hdot) / dt


def published_predict(model) -> Callable:
    """``predict(S, A) -> (mean, var)`` of the published model: the guard's mean, mix δ's variance.

    The variance is the GP residual's whatever the guard's weight w: the guard decides which mean
    is published, not how far the blimp is known. Its ``alternative`` mean (``weakest``) is the
    model with its full GP residual. (Early in a flight neither helps much: at 24 s of seed 0 the
    model still judged the realistic blimp to brake at 0.15 m/s², it brakes at 0.084: the one
    contact of that flight's kind is the nominal model's optimism, which only data corrects.)
    """
    def predict(S, A):
        mean, var = model.predict(S, A)
        return mean, var @ (model.gp_mix ** 2).T
    if hasattr(model, 'gp_mean'):
        predict.alternative = model.gp_mean
    return predict


def braking(predict: Callable, h_lo: float, h_hi: float, a_min: float, a_max: float, dt: float) -> np.ndarray:
    """(2,) pessimistic deceleration [m/s²] from rest: at the ceiling by a_min, at the floor by a_max."""
    return authority(predict, np.array([h_hi, h_lo]), np.zeros(2), np.array([a_min, a_max]), dt)


def viable(predict: Callable, X: np.ndarray, h_lo: float, h_hi: float, dt: float) -> np.ndarray:
    """Mask (n,) of the rows X (n, 3) = [h*, ḣ*, a*] from which the blimp can reach and stop.

    ``predict(S (n, 2), A (n, 1)) -> (mean (n, 2), var (n, 2))`` is the model of s'.
    """
    h, v = X[:, 0], X[:, 1]
    toward = np.where(v >= 0, 1.0, -1.0)
    alpha = authority(predict, h, v, toward, dt)
    with np.errstate(divide='ignore', invalid='ignore'):
        run_up = np.where(v == 0, 0.0, v ** 2 / (2 * alpha))
    start = h - toward * run_up
    mean, var = predict(X[:, :2], X[:, 2:3])
    sd = KAPPA * np.sqrt(np.maximum(var, 0.0))
    moving = np.where(mean[:, 1] >= 0, 1.0, -1.0)          # the direction of motion after a*
    h1, v1 = mean[:, 0] + moving * sd[:, 0], mean[:, 1] + moving * sd[:, 1]
    beta = authority(predict, h1, np.zeros_like(v1), -moving, dt)
    with np.errstate(divide='ignore', invalid='ignore'):
        stop = np.where(v1 == 0, 0.0, v1 ** 2 / (2 * beta))
    end = h1 + moving * stop
    walls = braking(predict, h_lo, h_hi, -1.0, 1.0, dt)
    ok = ((v == 0) | (alpha > 0)) & ((v1 == 0) | (beta > 0)) & np.all(np.isfinite(mean), axis=1)
    return ok & (np.minimum(start, end) >= h_lo) & (np.maximum(start, end) <= h_hi) \
        & stoppable(X[:, :2], walls, h_lo, h_hi) & stoppable(np.column_stack([h1, v1]), walls, h_lo, h_hi)
