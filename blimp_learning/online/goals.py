"""Goal heights: the height the operator asks for and the trim that holds it (docs/architecture.md §6).

A goal is a height h_g in the box's h range (a goal outside it is clipped, with a warning; a NaN
cancels). While one holds, the learner publishes the linearisation at the goal's equilibrium
x* = [h_g, 0, a_trim] instead of an exploration target: the trim a_trim is the action that holds
the blimp at rest at h_g by the published model, ḣ'(h_g, 0, a_trim) = 0 (with no learned model
the nominal one's, 0 for a nominal double integrator; with one, the action against the lift the
model has learned). The goal ends at a cancel or ``goal_timeout`` after its newest message.

A goal streamed (a joystick, a profile: a new height every period) moves: its rate, from its
two newest messages (``goal_rate``), makes the published target a steady motion
x* = [h_g, ḣ_g, a_g], a_g the action holding ḣ = ḣ_g at h_g by the model (``trim`` at ḣ_g), and
the MPC tracks it as a moving reference (control/mpc.py). Without it the regulator to a point at
rest lagged a 30 s sine of ±0.5 m by 2.3-2.6 s, a perfect model's flight as much as the nominal's
(docs/results/goals/analysis.txt).
"""
import math
from dataclasses import dataclass
from typing import Callable, Optional, Tuple

import numpy as np

#: Actions the trim is searched over (a grid over [a_min, a_max], then the sign change interpolated).
TRIM_GRID = 101
TRIM_SECANTS = 4   # secant steps refining the interpolated root (measured: 1e-12 m/s after 1-2 on the GP)
#: [s] two goal messages further apart than this are two goals, not one goal moving (the rate is 0).
GOAL_RATE_GAP = 1.0
#: [m/s] a rate above this between two messages is a jump (a step), not a motion (the rate is 0):
#: half the box's speed limit.
GOAL_MAX_RATE = 0.3
MODES = ('explore', 'goal')


@dataclass
class Goal:
    """A goal in force: its height h [m] (clipped to the box), the height asked, its newest message's time.

    ``rate`` [m/s]: how fast the goal moves (``goal_rate``), 0 for a goal standing still.
    """

    h: float
    asked: float
    since: float
    rate: float = 0.0

    def at(self, t: float) -> Tuple[float, float]:
        """(height, rate) of the goal at time t: moved on at its rate for up to GOAL_RATE_GAP, then still."""
        if self.rate == 0.0 or not 0.0 <= t - self.since <= GOAL_RATE_GAP:
            return self.h, 0.0
        return self.h + self.rate * (t - self.since), self.rate


def goal_rate(previous: Optional[Goal], h: float, t: float) -> float:
    """The rate [m/s] of a goal h asked at t after ``previous``: 0 unless it is a goal moving.

    A goal moves when its messages come at most GOAL_RATE_GAP apart and change by at most
    GOAL_MAX_RATE per second (a larger change is a step to a new height, not a motion).
    """
    if previous is None or not 0.0 < t - previous.since <= GOAL_RATE_GAP:
        return 0.0
    rate = (h - previous.h) / (t - previous.since)
    return float(rate) if abs(rate) <= GOAL_MAX_RATE else 0.0


def goal_height(z: float, h_lo: float, h_hi: float) -> Tuple[Optional[float], str]:
    """(the goal height, a warning or '') of an asked height z; (None, '') for NaN: a cancel.

    A z outside [h_lo, h_hi] (±inf included) is clipped to it, and the warning says so.
    """
    z = float(z)
    if math.isnan(z):
        return None, ''
    h = min(max(z, h_lo), h_hi)
    if h != z:
        return h, (f'goal z {z:g} m outside the box\'s heights [{h_lo:g}, {h_hi:g}] m: '
                   f'clipped to {h:g} m')
    return h, ''


def trim(predict: Callable, h: float, a_lo: float, a_hi: float, hdot: float = 0.0) -> float:
    """The action holding s = [h, ḣ] (at rest by default) by the model ``predict(S, A) -> (mean, var)``.

    The root of ḣ'(h, ḣ, a) − ḣ over [a_lo, a_hi]: on a grid of TRIM_GRID actions, the first sign
    change interpolated linearly, then up to TRIM_SECANTS secant steps on the model itself until
    its ḣ' at the trim is ḣ within 1e-12 m/s (the MPC tracks such a target as a steady motion,
    control/mpc.py STEADY_TOL; an exploration target's a* is no such root); where
    there is none (no action holds it by the model), the action of the smallest |ḣ' − ḣ|. A
    monotonic model has one root; the grid's spacing (0.02 over [−1, 1]) bounds how far the
    interpolation can be off where it is not.
    """
    a = np.linspace(a_lo, a_hi, TRIM_GRID)
    S = np.tile([float(h), float(hdot)], (TRIM_GRID, 1))
    miss = np.asarray(predict(S, a[:, None])[0], dtype=float)[:, 1] - float(hdot)   # ḣ' − ḣ
    if not np.all(np.isfinite(miss)):
        return float('nan')
    crossing = np.flatnonzero(np.sign(miss[:-1]) * np.sign(miss[1:]) <= 0)
    if crossing.size == 0:
        return float(a[int(np.argmin(np.abs(miss)))])
    i = int(crossing[0])
    d = miss[i + 1] - miss[i]
    root = float(a[i] if d == 0 else a[i] - miss[i] * (a[i + 1] - a[i]) / d)
    x0, m0 = (a[i], miss[i]) if root - a[i] <= a[i + 1] - root else (a[i + 1], miss[i + 1])
    for _ in range(TRIM_SECANTS if d != 0 else 0):   # secant steps on the model itself
        m1 = float(np.asarray(predict(S[:1], np.array([[root]]))[0], dtype=float)[0, 1]) - float(hdot)
        if not np.isfinite(m1) or abs(m1) <= 1e-12 or m1 == m0:
            break
        x0, m0, root = root, m1, float(np.clip(root - m1 * (root - x0) / (m1 - m0), a[i], a[i + 1]))
    return root + 0.0   # + 0.0: no −0
