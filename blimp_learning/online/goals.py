"""Goal heights: the height the operator asks for and the trim that holds it (docs/architecture.md §6).

A goal is a height h_g in the box's h range (a goal outside it is clipped, with a warning; a NaN
cancels). While one holds, the learner publishes the linearisation at the goal's equilibrium
x* = [h_g, 0, a_trim] instead of an exploration target: the trim a_trim is the action that holds
the blimp at rest at h_g by the published model, ḣ'(h_g, 0, a_trim) = 0 (with no learned model
the nominal one's, 0 for a nominal double integrator; with one, the action against the lift the
model has learned). The goal ends at a cancel or ``goal_timeout`` after its newest message.
"""
import math
from dataclasses import dataclass
from typing import Callable, Optional, Tuple

import numpy as np

#: Actions the trim is searched over (a grid over [a_min, a_max], then the sign change interpolated).
TRIM_GRID = 101
MODES = ('explore', 'goal')


@dataclass
class Goal:
    """A goal in force: its height h [m] (clipped to the box), the height asked, its newest message's time."""

    h: float
    asked: float
    since: float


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


def trim(predict: Callable, h: float, a_lo: float, a_hi: float) -> float:
    """The action holding s = [h, 0] at rest by the model ``predict(S, A) -> (mean, var)``.

    The root of ḣ'(h, 0, a) over [a_lo, a_hi]: on a grid of TRIM_GRID actions, the first sign
    change of ḣ' interpolated linearly; where ḣ' has none (no action holds h by the model), the
    action of the smallest |ḣ'|. A monotonic model has one root; the grid's spacing (0.02 over
    [−1, 1]) bounds how far the interpolation can be off where it is not.
    """
    a = np.linspace(a_lo, a_hi, TRIM_GRID)
    S = np.tile([float(h), 0.0], (TRIM_GRID, 1))
    hdot = np.asarray(predict(S, a[:, None])[0], dtype=float)[:, 1]
    if not np.all(np.isfinite(hdot)):
        return float('nan')
    crossing = np.flatnonzero(np.sign(hdot[:-1]) * np.sign(hdot[1:]) <= 0)
    if crossing.size == 0:
        return float(a[int(np.argmin(np.abs(hdot)))])
    i = int(crossing[0])
    d = hdot[i + 1] - hdot[i]
    return float(a[i] if d == 0 else a[i] - hdot[i] * (a[i + 1] - a[i]) / d) + 0.0   # + 0.0: no −0
