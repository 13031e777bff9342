"""Targets the blimp can reach and stop from inside the box (docs/architecture.md §6).

A target x* = [h*, ḣ*, a*] of a [position, velocity] state is viable when, by a pessimistic
model of the blimp,

1. the run-up fits behind it: accelerating at full thrust from rest to ḣ* takes the distance
   ḣ*² / (2 α), and h* − sign(ḣ*)·ḣ*² / (2 α) lies in the box; α is the acceleration toward ḣ*
   at the target's speed, where drag (as far as it is learned) takes most of the thrust;
2. the blimp stops inside the box after it: one period at ḣ* (the transition asked for), then
   full thrust against the motion, h* + ḣ* dt + sign(ḣ*)·ḣ*² / (2 β) in the box; β is the braking
   deceleration at rest, where drag no longer helps.

α and β are the published model's mean change of ḣ over one period at a = ±1, less KAPPA
standard deviations of the GP residual it uses (the guard's w·δ: w·σ), per second. So the
weaker direction's authority, the learned asymmetry and the drag count only as far as the
model has learned them; where the guard keeps an output nominal, and before a GP is fitted,
the nominal model (prior_A, prior_B) gives them. Where α or β is not positive (a speed beyond what
the thrust holds against drag, or a blimp that cannot brake) nothing at speed is viable.
"""
from typing import Callable

import numpy as np

KAPPA = 2.0   # standard deviations of the model's prediction taken off its authority


def authority(predict: Callable, h: np.ndarray, hdot: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Pessimistic acceleration sign(a)·(E[ḣ'] − ḣ)/dt − KAPPA·σ/dt at (h, ḣ, a), a = ±1 (n,)."""
    mean, var = predict(np.column_stack([h, hdot]), a.reshape(-1, 1))
    return (np.sign(a) * (mean[:, 1] - hdot) - KAPPA * np.sqrt(np.maximum(var[:, 1], 0.0))) / dt


def published_predict(model) -> Callable:
    """``predict(S, A) -> (mean, var)`` of the published model: the guard's mean, w·(mix δ)'s variance."""
    def predict(S, A):
        mean, var = model.predict(S, A)
        return mean, (var @ (model.gp_mix ** 2).T) * model.gp_weight ** 2
    return predict


def viable(predict: Callable, X: np.ndarray, h_lo: float, h_hi: float, dt: float) -> np.ndarray:
    """Mask (n,) of the rows X (n, 3) = [h*, ḣ*, a*] from which the blimp can reach and stop.

    ``predict(S (n, 2), A (n, 1)) -> (mean (n, 2), var (n, 2))`` is the model of s'.
    """
    h, v = X[:, 0], X[:, 1]
    toward = np.where(v >= 0, 1.0, -1.0)
    alpha = authority(predict, h, v, toward, dt)
    beta = authority(predict, h, np.zeros_like(v), -toward, dt)
    with np.errstate(divide='ignore', invalid='ignore'):
        run_up = np.where(v == 0, 0.0, v ** 2 / (2 * alpha))
        stop = np.where(v == 0, 0.0, v ** 2 / (2 * beta))
    start = h - toward * run_up
    end = h + v * dt + toward * stop
    ok = (v == 0) | ((alpha > 0) & (beta > 0))
    return ok & (np.minimum(start, end) >= h_lo) & (np.maximum(start, end) <= h_hi) \
        & (h >= h_lo) & (h <= h_hi)
