"""How the controller tracked a recorded run's targets: the time from publish to reaching each.

For each distinct target, the time from its publish stamp to the first state within the
controller's tolerance of s* (no rclpy).
"""
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from blimp_learning.bag.recorded import Run


@dataclass
class TargetTrack:
    """One distinct target: publish stamp, x*, and when (if) a state came within tolerance."""

    t: float
    s_star: np.ndarray
    a_star: np.ndarray
    until: float                   # when the next target replaced it (inf: last one)
    reached_at: Optional[float]

    @property
    def time_to_reach(self) -> Optional[float]:
        """Seconds from publish to the first state within tolerance, or None."""
        return None if self.reached_at is None else self.reached_at - self.t


@dataclass
class Tracking:
    """The controller's tracking of the run's targets."""

    targets: List[TargetTrack]
    tolerance: np.ndarray

    @property
    def reached(self) -> int:
        """Targets a state came within tolerance of before the next target."""
        return sum(t.reached_at is not None for t in self.targets)

    @property
    def abandoned(self) -> int:
        """Targets replaced before any state came within tolerance."""
        return sum(t.reached_at is None and np.isfinite(t.until) for t in self.targets)

    @property
    def open(self) -> int:
        """The last target, if the bag ended before it was reached."""
        return sum(t.reached_at is None and not np.isfinite(t.until) for t in self.targets)

    def times(self) -> np.ndarray:
        """Times to reach [s] of the reached targets."""
        return np.array([t.time_to_reach for t in self.targets if t.reached_at is not None], float)


def tracking(run: Run, tolerance) -> Tracking:
    """Per distinct recorded target (consecutive equal x* merged), the time to reach it."""
    tol = np.asarray(tolerance, float)
    tg = run.targets
    x = np.column_stack([tg.s_star, tg.a_star]) if len(tg.t) else np.zeros((0, 3))
    starts = [i for i in range(len(x)) if i == 0 or not np.array_equal(x[i], x[i - 1])]
    st_t, st_s = run.states.stamp, run.states.s
    out = []
    for k, i in enumerate(starts):
        t0 = tg.stamp[i]
        t1 = tg.stamp[starts[k + 1]] if k + 1 < len(starts) else np.inf
        sel = (st_t >= t0) & (st_t < t1)
        close = np.all(np.abs(st_s[sel] - tg.s_star[i]) <= tol, axis=1)
        hit = np.flatnonzero(close)
        out.append(TargetTrack(float(t0), tg.s_star[i], tg.a_star[i], float(t1),
                               float(st_t[sel][hit[0]]) if len(hit) else None))
    return Tracking(out, tol)
