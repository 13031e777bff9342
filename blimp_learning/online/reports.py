"""What one cycle of the online learner gives: the publication and the cycle's report."""
from collections import Counter
from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class Publication:
    """What one cycle publishes: the target and the model's linearisation at it."""

    model_seq: int
    s_star: np.ndarray
    a_star: np.ndarray
    A: np.ndarray
    B: np.ndarray
    f: np.ndarray
    f_ends: Optional[np.ndarray] = None    # (2, n) the published mean s' at (s*, a_min), (s*, a_max)
    braking: Optional[np.ndarray] = None   # (2,) [m/s²] from rest at the ceiling, at the floor, pessimistic


@dataclass
class CycleReport:
    """Health of one cycle, for /diagnostics and logs."""

    t: float
    active_set_size: int
    fit_seconds: float = 0.0
    nll: float = float('nan')
    best_gain: float = float('nan')
    refit: bool = False
    converged: bool = False
    reason: str = ''
    model_ok: bool = True
    n_posterior: int = 0        # transitions the posterior is conditioned on
    sparse: bool = False        # through the sparse posterior
    gp_weight: tuple = ()       # per output: the share of the GP's residual used (the guard)
    gp_matched: tuple = ()      # per output: True when that residual is the matched one
    held_out_vs_nominal: tuple = ()   # per output: the guard's held-out squared error ÷ the nominal model's
    change_statistic: float = float('nan')   # the change detector's larger CUSUM sum (block std devs)
    counts: Counter = field(default_factory=Counter)
    held_out_rmse: tuple = ()            # per output, the published model's on its latest held-out check
    nominal_held_out_rmse: tuple = ()    # ...and the nominal model's, on the same transitions
    problem: str = ''                    # why the learner cannot learn ('' while it can: online.health)
    mode: str = 'explore'                # 'goal' while the operator's goal holds (online.goals)
    goal_h: float = float('nan')         # the goal height [m] in goal mode
    trim: float = float('nan')           # the action holding it by the published model

    def set_guard(self, weight, mix) -> None:
        """The guard's weights (n,) and, per output, whether its residual is the matched one (mix (n, n))."""
        self.gp_weight = tuple(float(w) for w in weight)
        self.gp_matched = tuple(bool(not np.array_equal(row, e))
                                for row, e in zip(mix, np.eye(len(weight)), strict=True))


def gain_text(gain: float) -> str:
    """A best information gain for a log line: '-' until there is one (never 'nan')."""
    return f'{gain:.3f}' if np.isfinite(gain) else '-'

