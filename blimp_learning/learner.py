"""The online learner's cycle (paper Algorithm 1 run online; docs/architecture.md), without ROS.

Between cycles the learner sees transitions (from ``transitions.TransitionPairer``); every
retrain period the node calls ``cycle(t)``, which

1. admits to the active set the transition that reached the current target (within a tolerance
   scaled by the box) or, when the target timed out, the one that came closest; and
   ``coverage_per_cycle`` of the new transitions farthest from the active set. At ``max_active``
   a newcomer replaces the older member of the closest pair (the most redundant one);
2. refits the hyperparameters on the active set every ``refit_every`` admissions (with restarts
   when the set grew ``full_fit_growth``-fold since the last such fit, else warm-only);
3. conditions the posterior on every accepted transition of the last ``window`` (``data='all'``):
   exactly while they are at most ``exact_max``, beyond that through the sparse posterior
   (``gp.sparse``) whose ``n_inducing`` inducing inputs are spread over the active set, updated
   per transition and rebuilt only when the hyperparameters change. ``data='active'``
   conditions on the active set alone;
4. scores a candidate set over the box and picks the next target(s) by the configured rule;
5. returns what to publish: the target x* = [s*, a*] and the linearisation [A | B | f*] there.

The guard (``guard``, model_output 'residual'): after each conditioning, the newest GUARD_WINDOW
transitions of the posterior are cross-validated in GUARD_FOLDS blocks of consecutive ones: the
GP's residual δ = g(x) at each from the posterior without its block (``held_out_gp_mean``,
closed form), against the observed residual r = s' − (A0 s + B0 a), per output. The
least-squares weight β̂ = Σδr / Σδ² says how much of δ the data bear out; the model uses the
residual scaled by w = clip(β̂ − guard_z·se(β̂), 0, 1). A weight w ≤ β̂ lowers the expected
squared error below the nominal model's whenever β̂ > 0 (the error is quadratic in w with its
minimum at β̂), so an output the GP does not improve stays nominal, and one it improves moves to
the GP as the evidence grows. Each output may use instead the residual that enters through the
actuators (``matched_residual``), whichever removes more held-out squared error. Cross-validating
the current posterior rather than scoring each transition by the model of its time: the old
models' errors had held ḣ's weight down, at 1.2-1.3x the error of the unguarded model at 60 and
120 s (docs/results/settings/guard).

Until ``n_initial`` points are in the active set there is no GP: targets are drawn at random
from the box (seeded, so every method starts from the same points) and the Jacobians come from
the nominal linear model ``prior_A``, ``prior_B`` of the configuration. With ``model_output='residual'``
(the default) that model is also the GP's mean function: measured in the closed loop, a zero-mean
GP's Jacobians at 4-10 points drove the blimp out of its box (344 of 800 transitions), the
nominal-mean model's kept it flying.
"""
import copy
import io
import os
import time
import zipfile
from collections import Counter, deque
from dataclasses import dataclass, field, fields
from typing import List, Optional

import numpy as np

from blimp_learning.active import select
from blimp_learning.active.flight import flight_select
from blimp_learning.change import ChangeDetector
from blimp_learning.gp import MOGP, DynamicsModel, LinearMean
from blimp_learning.previous_action import PreviousActionModel, with_previous
from blimp_learning.transitions import Transition

FILE_FORMAT = 'blimp_learning.OnlineLearner/1'
# What the model outputs: 'residual' is s' with the nominal linear model (prior_A, prior_B) as the
# GP's mean function, 'delta' s' − s, 'next' s' (the paper).
MODEL_OUTPUTS = ('residual', 'delta', 'next')
# Settings renamed since runs were recorded: old name -> (new name, old value -> new value).
RENAMED = {'target': ('model_output', {'prior': 'residual'})}
RULES = ('paper', 'joint', 'alc', 'mi', 'random', 'grid', 'flight', 'default')
DATA = ('all', 'active')
# The guard's evidence: (GP residual, observed residual) of the newest GUARD_WINDOW transitions
# of the posterior per output, each GP residual predicted without its fold of GUARD_FOLDS
# consecutive ones; the weight is the lower guard_z-standard-error bound of their regression
# slope, 0 below GUARD_MIN of them. Folds of 100 transitions (25 s of flight) rather than 40:
# with 10 folds h reached 1.19x nominal in one of 20 realistic flights (bench_guard).
GUARD_WINDOW = 400
GUARD_FOLDS = 4
GUARD_MIN = 30
# After a detected change the model keeps at least CHANGE_KEEP transitions: those flown since it
# began (the detector's onset), or the newest CHANGE_KEEP if that is fewer.
CHANGE_KEEP = 40
FLIGHT_T0 = 2.5   # s added to every flight time of the 'flight' rule: one retrain period


def renamed_settings(values: dict) -> dict:
    """A copy of learner settings by name with the names and values of RENAMED brought up to date.

    ValueError if a setting is given under both its old and its new name.
    """
    out = dict(values)
    for old, (new, value_map) in RENAMED.items():
        if old in out:
            if new in out:
                raise ValueError(f'parameter {old}: renamed {new}, and both are given')
            value = out.pop(old)
            out[new] = value_map.get(value, value) if isinstance(value, str) else value
    return out


@dataclass
class LearnerConfig:
    """Settings of the online learner (the learner node's parameters, in SI units).

    ``x_lo``/``x_hi`` bound the state-action box [s, a] that candidates come from;
    ``reach_tolerance`` is the fraction of each box side within which a transition counts as
    having reached the target; ``prior_A``/``prior_B`` the bootstrap linear model.
    """

    dt: float = 0.25
    x_lo: tuple = (-1.0, -0.6, -1.0)
    x_hi: tuple = (1.0, 0.6, 1.0)
    n_actions: int = 1
    rule: str = 'paper'          # measured best online (docs/results/online); 'default' is select's (ALC)
    targets_per_cycle: int = 1
    n_candidates: int = 1000
    n_initial: int = 4
    refit_every: int = 8
    full_fit_growth: float = 2.0
    gain_threshold: float = 0.0
    reach_tolerance: float = 0.1
    target_timeout: float = 15.0
    max_active: int = 200
    buffer_size: int = 20000
    model_output: str = 'residual'   # what the GP learns: MODEL_OUTPUTS
    noise_floor: float = 1e-3
    length_floor: float = 0.0   # GP length scales ≥ this fraction of each box side (0: the GP's own)
    restarts: int = 2
    seed: int = 0
    prior_A: tuple = (1.0, 0.25, 0.0, 1.0)   # row-major n×n
    prior_B: tuple = (0.0049, 0.04)          # row-major n×m (zero-order hold, config/learner.yaml)
    data: str = 'all'            # 'all': every accepted transition informs the posterior; 'active'
    window: int = 2400           # transitions in the posterior: the newest (older ones forgotten)
    exact_max: int = 300         # exact conditioning up to this many transitions, sparse beyond
    n_inducing: int = 64         # inducing inputs of the sparse posterior: spread out over the active set
    coverage_per_cycle: int = 2  # new transitions admitted to the active set per cycle for coverage
    guard: bool = True           # per output, the nominal model until the GP predicts better
    guard_z: float = 1.0         # standard errors below the slope the guard's weight is taken at
    change_threshold: float = 6.0   # the change detector's CUSUM threshold, block std devs (0: off)
    previous_action: bool = False   # the previous period's command as a model input: x = [s, a_prev, a]

    def validate(self) -> 'LearnerConfig':
        """Raise ValueError naming the first bad setting; return self.

        Checks run in order and each only once the ones before it hold (a box of the wrong
        size is blamed on the box, not on the prior sized from it).
        """
        lo, hi = np.ravel(np.asarray(self.x_lo, float)), np.ravel(np.asarray(self.x_hi, float))
        n = lo.size - self.n_actions
        A0, B0 = np.asarray(self.prior_A, float), np.asarray(self.prior_B, float)
        checks = [
            ('dt', lambda: 0 < self.dt < np.inf, 'must be positive and finite'),
            ('n_actions', lambda: self.n_actions >= 1, 'must be at least 1'),
            ('x_lo', lambda: n > 0, f'must have more than n_actions ({self.n_actions}) values'),
            ('x_hi', lambda: hi.shape == lo.shape, f'must have as many values as x_lo ({lo.size})'),
            ('x_lo', lambda: bool(np.all(np.isfinite(lo))), 'must be finite (candidates come from the box)'),
            ('x_hi', lambda: bool(np.all(np.isfinite(hi))), 'must be finite (candidates come from the box)'),
            ('x_hi', lambda: bool(np.all(hi > lo)), 'every bound of x_hi must exceed x_lo'),
            ('rule', lambda: self.rule in RULES, f'must be one of {", ".join(RULES)}'),
            ('targets_per_cycle', lambda: self.targets_per_cycle >= 1, 'must be at least 1'),
            ('n_candidates', lambda: self.n_candidates >= 1, 'must be at least 1'),
            ('n_initial', lambda: self.n_initial >= 2, 'must be at least 2'),
            ('refit_every', lambda: self.refit_every >= 1, 'must be at least 1'),
            ('full_fit_growth', lambda: 1 <= self.full_fit_growth < np.inf, 'must be finite and at least 1'),
            ('gain_threshold', lambda: 0 <= self.gain_threshold < np.inf, 'must be finite and non-negative'),
            ('reach_tolerance', lambda: 0 < self.reach_tolerance <= 1, 'must be in (0, 1]'),
            ('target_timeout', lambda: self.target_timeout > 0, 'must be positive'),
            ('max_active', lambda: self.max_active > self.n_initial, 'must exceed n_initial'),
            ('data', lambda: self.data in DATA, f'must be one of {", ".join(DATA)}'),
            ('window', lambda: self.window >= 1, 'must be at least 1'),
            ('exact_max', lambda: self.exact_max >= 0, 'must be non-negative'),
            ('n_inducing', lambda: self.n_inducing >= 1, 'must be at least 1'),
            ('coverage_per_cycle', lambda: self.coverage_per_cycle >= 0, 'must be non-negative'),
            ('change_threshold', lambda: 0 <= self.change_threshold < np.inf, 'must be finite, ≥ 0 (0: off)'),
            ('guard_z', lambda: 0 <= self.guard_z < np.inf, 'must be finite and non-negative'),
            ('previous_action', lambda: isinstance(self.previous_action, (bool, np.bool_)),
             'must be true or false'),
            ('buffer_size', lambda: self.buffer_size >= 1, 'must be at least 1'),
            ('model_output', lambda: self.model_output in MODEL_OUTPUTS,
             f'must be one of {", ".join(MODEL_OUTPUTS)}'),
            ('noise_floor', lambda: 0 < self.noise_floor < np.inf, 'must be positive and finite'),
            ('length_floor', lambda: 0 <= self.length_floor <= 10, 'must be in [0, 10] (of a box side)'),
            ('restarts', lambda: self.restarts >= 0, 'must be non-negative'),
            ('seed', lambda: self.seed >= 0, 'must be non-negative'),
            ('prior_A', lambda: A0.size == n * n, f'must have {n * n} values (row-major {n}x{n})'),
            ('prior_B', lambda: B0.size == n * self.n_actions,
             f'must have {n * self.n_actions} values (row-major {n}x{self.n_actions})'),
            ('prior_A', lambda: bool(np.all(np.isfinite(A0))), 'must be finite'),
            ('prior_B', lambda: bool(np.all(np.isfinite(B0))), 'must be finite'),
            ('prior_B', lambda: _controllable(*self.prior()),
             'the nominal model (prior_A, prior_B) is not controllable: the controller cannot steer by it'),
        ]
        for name, ok, why in checks:
            if not ok():
                raise ValueError(f'parameter {name}: {why}')
        return self

    def prior(self) -> tuple:
        """(A0 (n, n), B0 (n, m)) of the nominal linear model."""
        n = len(self.x_lo) - self.n_actions
        return (np.reshape(np.asarray(self.prior_A, float), (n, n)),
                np.reshape(np.asarray(self.prior_B, float), (n, self.n_actions)))

    def nominal(self, S, A) -> np.ndarray:
        """The nominal model's next state A0 s + B0 a for rows S (N, n), A (N, m), or one s, a."""
        A0, B0 = self.prior()
        return np.asarray(S, float) @ A0.T + np.asarray(A, float) @ B0.T


def _controllable(A: np.ndarray, B: np.ndarray) -> bool:
    """Kalman's rank test: [B, AB, ..., A^(n-1) B] has rank n."""
    blocks, block = [], B
    for _ in range(A.shape[0]):
        blocks.append(block)
        block = A @ block
    return np.linalg.matrix_rank(np.hstack(blocks)) == A.shape[0]


def _non_finite(gp, nll: float) -> str:
    """What of a fitted GP's state is non-finite ('' if nothing): the LML, params or weights."""
    if not np.isfinite(nll):
        return 'log marginal likelihood'
    for key, value in getattr(gp, 'params_', {}).items():
        if not np.all(np.isfinite(value)):
            return f'hyperparameter {key}'
    if not np.all(np.isfinite(getattr(gp, 'alpha_', 0.0))):
        return 'posterior weights'
    if gp.is_sparse and not np.all(np.isfinite(gp.sparse_.weights)):
        return 'sparse posterior weights'
    return ''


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


def guard_weight(pairs, z: float = 1.0) -> float:
    """Weight in [0, 1] of a GP residual from (δ, r) pairs: the lower z-se bound of r ~ β δ."""
    if len(pairs) < GUARD_MIN:
        return 0.0
    d, r = np.array(pairs, dtype=float).T
    dd = float(d @ d)
    if not dd > 0:
        return 0.0
    beta = float(d @ r) / dd
    se = np.sqrt(np.sum((r - beta * d) ** 2) / (d.size - 1) / dd)
    return float(np.clip(beta - z * se, 0.0, 1.0))


def unguarded(model):
    """``model`` with each output's own full GP residual (weight 1, no mix), changed in place."""
    model.gp_weight, model.gp_mix = np.ones(model.n_state), np.eye(model.n_state)
    return model


def error_removed(pairs, w: float) -> float:
    """Squared error of the observed residuals r the weighted GP residual w·δ removes: w(2Σδr − wΣδ²)."""
    d, r = np.asarray(pairs, dtype=float).T
    return float(w * (2 * d @ r - w * d @ d))


def matched_residual(B0: np.ndarray) -> np.ndarray:
    """The projection B0 B0⁺ (n, n) of the GP's residuals onto the nominal actuator directions.

    A force the nominal model misses (drag, lift, asymmetric thrust) acts like a command error:
    it changes s' by B0 times an unknown input, so h's residual is (dt/2)·ḣ's. ḣ's residual is
    learned ~10x above its noise, h's is a tenth of it: through this row h learns from ḣ
    (measured, 20 seeds x 2 blimps: h 0.61-0.65x nominal at 120 s against 0.77-0.79x with its
    own residual alone, docs/results/settings/guard).
    """
    return B0 @ np.linalg.pinv(B0)


@dataclass
class Publication:
    """What one cycle publishes: the target and the model's linearisation at it."""

    model_seq: int
    s_star: np.ndarray
    a_star: np.ndarray
    A: np.ndarray
    B: np.ndarray
    f: np.ndarray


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
    change_statistic: float = float('nan')   # the change detector's larger CUSUM sum (block std devs)
    counts: Counter = field(default_factory=Counter)


class OnlineLearner:
    """Active set, model and target queue of the online loop (thread-safe use: one caller)."""

    #: Settings read at each use, so a change applies from the next cycle; the others build the
    #: box, random source, buffer and model at construction and are fixed for its lifetime.
    RECONFIGURABLE = frozenset({'rule', 'targets_per_cycle', 'n_candidates', 'n_initial', 'refit_every',
                                'full_fit_growth', 'gain_threshold', 'reach_tolerance', 'target_timeout',
                                'max_active', 'coverage_per_cycle', 'guard', 'guard_z', 'change_threshold'})

    def reconfigure(self, config: LearnerConfig) -> None:
        """Use ``config`` from the next cycle; ValueError naming a fixed setting it changes."""
        new = LearnerConfig(**{f.name: getattr(config, f.name) for f in fields(LearnerConfig)}).validate()
        for f in fields(LearnerConfig):
            if f.name not in self.RECONFIGURABLE and getattr(new, f.name) != getattr(self.config, f.name):
                raise ValueError(f'parameter {f.name}: fixed at start-up; restart the node to change it')
        self.config = new

    def __init__(self, config: LearnerConfig, model: Optional[DynamicsModel] = None):
        self.config = config.validate()
        self.lo = np.asarray(config.x_lo, dtype=float)
        self.hi = np.asarray(config.x_hi, dtype=float)
        self.n_states = self.lo.size - config.n_actions
        self.rng = np.random.default_rng(config.seed)
        self.buffer: deque = deque(maxlen=config.buffer_size)
        self.active: List[Transition] = []
        self.model = model
        self.fitted = model is not None and model.gp.is_fitted
        self.model_seq = 0
        self.queue: List[np.ndarray] = []      # pending targets x* = [s*, a*]
        self.target: Optional[np.ndarray] = None
        self.target_since = 0.0
        self.best: Optional[Transition] = None  # closest transition to the target so far
        self.best_dist = np.inf
        self.reached_best = False
        self.converged = False
        self.counts: Counter = Counter()
        self.posterior: deque = deque()         # transitions the posterior is conditioned on
        self._pending: deque = deque(maxlen=config.window)   # observed, not yet in the posterior
        self._sparse = False                    # the posterior is the sparse one
        self._active_changed = False            # inducing inputs to move at the next update
        self._change = ChangeDetector(self.n_states, np.inf)   # its threshold: change_threshold, at each use
        self._since_refit = 0
        self._full_fit_size = 0   # active-set size at the last fit with restarts (0: none yet)
        self._hold_pub: Optional[Publication] = None
        self._grid_used = 0
        self._last_state = np.zeros(self.n_states)   # where the blimp is: the newest s'

    # --- data --------------------------------------------------------------------------------

    def _distance(self, x: np.ndarray) -> float:
        """Largest per-dimension distance to the target in units of the box sides."""
        return float(np.max(np.abs(x - self.target) / (self.hi - self.lo)))

    def observe(self, tr: Transition) -> None:
        """Buffer a transition and track how close it came to the current target.

        ``transitions`` counts every transition handed here, accepted or not: a bag's re-run
        (``bag.rerun``) feeds, per cycle, as many of the run's transitions as that count, so a
        transition the learner refused must be counted too or the re-run falls one behind.
        Those that do not enter the buffer are also counted by reason: one with a non-finite
        value, or one more than a box side outside the box (its x or s'; with
        ``previous_action`` its a_prev too), under ``rejected_transition``; with
        ``previous_action`` one without a_prev (after a gap) under ``no_previous_action``.
        """
        self.counts['transitions'] += 1
        x, n = tr.x, self.n_states
        span = self.hi - self.lo
        lo, hi = self.lo - span, self.hi + span
        if not (np.isfinite(tr.t) and np.all(np.isfinite(x)) and np.all(np.isfinite(tr.s_next))
                and np.all((x >= lo) & (x <= hi)) and np.all((tr.s_next >= lo[:n]) & (tr.s_next <= hi[:n]))):
            self.counts['rejected_transition'] += 1
            return
        if self.config.previous_action:
            if tr.a_prev is None:   # the first transition after a gap: no previous command is made up
                self.counts['no_previous_action'] += 1
                return
            a_prev = np.ravel(np.asarray(tr.a_prev, dtype=float))
            if not (a_prev.size == self.config.n_actions and np.all(np.isfinite(a_prev))
                    and np.all((a_prev >= lo[n:]) & (a_prev <= hi[n:]))):
                self.counts['rejected_transition'] += 1
                return
        self.buffer.append(tr)
        self._pending.append(tr)
        self._last_state = tr.s_next
        if self.target is None:
            return
        d = self._distance(x)
        if d < self.best_dist:
            self.best, self.best_dist = tr, d
            self.reached_best = d <= self.config.reach_tolerance

    # --- the cycle ---------------------------------------------------------------------------

    def cycle(self, t: float) -> tuple:
        """One retrain cycle at time t: (Publication or None, CycleReport)."""
        report = CycleReport(t=t, active_set_size=len(self.active))
        if self.target is not None and t < self.target_since:
            # The clock went back (a sim reset): time the target from now, not from the future.
            self.target_since = t
            self.counts['clock_backwards'] += 1
        added = self._collect(t)
        if self.config.data == 'all':
            added = self._cover() or added
        fresh = self.config.data == 'all' and bool(self._pending)   # new transitions to condition on
        if len(self.active) >= self.config.n_initial and (added or fresh):
            self._update_model(report)
        if self.config.data == 'active':
            self._pending.clear()
        report.active_set_size = len(self.active)
        report.n_posterior = len(self.posterior) if self.config.data == 'all' else len(self.active)
        report.sparse = self._sparse
        if self._guarded():
            report.gp_weight = tuple(float(w) for w in self.model.gp_weight)
            report.gp_matched = tuple(bool(not np.array_equal(row, e)) for row, e in
                                      zip(self.model.gp_mix, np.eye(self.n_states), strict=True))
        if self.target is None and not self.converged:
            try:
                self._next_target(t, report)
            except Exception as exc:  # noqa: BLE001 -- a scoring failure must not stop the loop
                self.queue = []
                self.counts['select_failed'] += 1
                report.model_ok, report.reason = False, f'target selection failed: {exc!r}'
        report.converged = self.converged
        report.counts = self.counts.copy()
        if self.target is None:
            return (self._hold() if self.converged else None), report
        return self._publication(self.target), report

    def _collect(self, t: float) -> bool:
        """Admit the transition that reached (or came closest to) the target to the active set."""
        if self.target is None:
            return False
        timed_out = t - self.target_since >= self.config.target_timeout
        if not (self.reached_best or timed_out):
            return False
        self.counts['reached' if self.reached_best else 'abandoned'] += 1
        tr = self.best
        self.target, self.best, self.best_dist, self.reached_best = None, None, np.inf, False
        if tr is None:
            return False
        self._admit(tr)
        return True

    def _scaled(self, rows) -> np.ndarray:
        return (np.array([tr.x for tr in rows]) - self.lo) / (self.hi - self.lo)

    def _cover(self) -> bool:
        """Admit the new transitions farthest from the active set (coverage of box and time)."""
        picked = False
        for _ in range(self.config.coverage_per_cycle):
            fresh = [tr for tr in self._pending if not any(tr is a for a in self.active)]
            if not fresh:
                break
            if self.active:
                d = np.min(np.linalg.norm(self._scaled(fresh)[:, None] - self._scaled(self.active)[None],
                                          axis=2), axis=1)
                tr = fresh[int(np.argmax(d))]
            else:
                tr = fresh[-1]
            self._admit(tr)
            picked = True
        return picked

    def _admit(self, tr: Transition) -> None:
        """Add tr to the active set; at max_active drop the older member of the closest pair."""
        self.active.append(tr)
        if len(self.active) > self.config.max_active:
            X = self._scaled(self.active)
            D = np.linalg.norm(X[:, None] - X[None], axis=2)
            D[np.diag_indices_from(D)] = np.inf
            i, j = np.unravel_index(int(np.argmin(D)), D.shape)
            older = i if self.active[i].t <= self.active[j].t else j
            del self.active[older]
            self.counts['replaced'] += 1
        self._since_refit += 1
        self._active_changed = True

    def _rows(self, rows):
        """(S (N, n), A (N, m), S' (N, n)) of transitions; A (N, 2m) = [a_prev, a] with previous_action."""
        n, m = self.n_states, self.config.n_actions
        A = np.array([tr.a for tr in rows]).reshape(-1, m)
        if self.config.previous_action:
            A = np.hstack([np.array([tr.a_prev for tr in rows]).reshape(-1, m), A])
        return (np.array([tr.s for tr in rows]).reshape(-1, n), A,
                np.array([tr.s_next for tr in rows]).reshape(-1, n))

    def _model_inputs(self, X: np.ndarray) -> np.ndarray:
        """The model's inputs at state-actions X (N, n + m): [s, a_prev, a] with a_prev = a held."""
        if not self.config.previous_action:
            return X
        n = self.n_states
        return np.hstack([X[:, :n], with_previous(X[:, :n], X[:, n:], self.config.n_actions)])

    def exact_reference(self):
        """The model conditioned exactly on every buffered transition, hyperparameters and guard kept.

        What the learner would publish with no budget: the reference of docs/architecture.md §7.
        """
        ref = copy.deepcopy(self.model)
        ref.condition(*self._rows(self.buffer))
        return ref

    def _validate(self, rows, report: CycleReport) -> None:
        """Score transitions not yet in the model: the change detector's evidence."""
        if not rows:
            return
        S, A, S1 = self._rows(rows)
        # The GP's own prediction: its variance describes its error, not that of the guard's
        # shrunken mean nominal + w·δ, whose bias (1 − w)·δ varies over the box.
        gp_mean, var = self.model.gp_mean(S, A), self.model.predict(S, A)[1]
        z = (S1 - gp_mean) / np.sqrt(var + self.model.gp.noise_var)
        self._change.threshold = self.config.change_threshold or np.inf
        skipped = self._change.skipped
        changed = self._change.update(z)
        if self._change.skipped > skipped:
            self.counts['change_skipped'] += self._change.skipped - skipped   # a non-finite prediction
        report.change_statistic = self._change.statistic
        if changed:
            self._forget_before_change(report)

    def _forget_before_change(self, report: CycleReport) -> None:
        """The blimp no longer behaves as the model says: keep only what was flown since.

        The posterior and the active set keep the transitions since the change (the guard's
        evidence is the posterior's), a new target is chosen. The hyperparameters stay and are
        refitted, warm, on the usual schedule: a full refit on the ~20 points left found a ḣ model
        flat in a (length scale 885 against 3.4 before) and left the ḣ error at 1.1x the nominal
        model's for five minutes after a +0.08 N lift step; warm, it was at 0.2-0.4x within two.
        """
        self.counts['change_detected'] += 1
        keep = max(CHANGE_KEEP, self._change.seen - self._change.onset)
        report.reason = (f'change detected (CUSUM over {self.config.change_threshold:g}); '
                         f'keeping the newest {keep}')
        recent = (list(self.posterior) + list(self._pending))[-keep:]
        t_cut = recent[0].t
        self.posterior, self._pending = deque(), deque(recent, maxlen=self.config.window)
        self.active = [tr for tr in self.active if tr.t >= t_cut]
        for tr in recent[::max(1, keep // (2 * self.config.n_initial))]:
            if len(self.active) >= 2 * self.config.n_initial:
                break
            if not any(tr is a for a in self.active):
                self.active.append(tr)
        self._active_changed = True
        self.queue, self.target, self.best, self.best_dist, self.reached_best = [], None, None, np.inf, False

    def _guarded(self) -> bool:
        """Whether the model has a mean function for the guard to fall back to."""
        return getattr(self.model, 'mean', None) is not None

    def _apply_guard(self) -> None:
        """The guard's residuals and weights from the blocked cross-validation of the posterior.

        Per output, of its own GP residual and the matched one (``matched_residual``), the one
        whose guard weight removes more of the squared error on the held-out transitions.
        """
        if not (self.config.guard and self._guarded()):
            return
        n = self.n_states
        rows = list(self.posterior)[-GUARD_WINDOW:]
        weight, mix = np.zeros(n), np.eye(n)
        if len(rows) >= GUARD_MIN:
            S, A, S1 = self._rows(rows)
            folds = np.array_split(np.arange(len(rows)), GUARD_FOLDS)
            nominal = self.model.mean(S, A)
            delta, r = self.model.held_out_gp_mean(S, A, S1, folds) - nominal, S1 - nominal
            own, matched = np.eye(n), matched_residual(self.config.prior()[1])
            for i in range(n):
                removed = -np.inf
                for row in (own[i], matched[i]):   # own first: it wins a tie
                    pairs = np.column_stack([delta @ row, r[:, i]])
                    w = guard_weight(pairs, self.config.guard_z)
                    gain = error_removed(pairs, w)
                    if gain > removed:
                        removed, weight[i], mix[i] = gain, w, row
        self.model.gp_weight, self.model.gp_mix = weight, mix

    def _sync_posterior(self, rebuild: bool) -> None:
        """Condition on the new transitions, forget those past the window, move inducing inputs."""
        c = self.config
        new, self._pending = list(self._pending), deque(maxlen=c.window)
        self.posterior.extend(new)
        old = [self.posterior.popleft() for _ in range(max(0, len(self.posterior) - c.window))]
        if len(self.posterior) <= c.exact_max:
            self.model.condition(*self._rows(self.posterior))
            self._sparse = False
        elif rebuild or not self._sparse:
            self.model.condition(*self._rows(self.posterior), inducing=self._inducing())
            self._sparse = True
        else:
            if new:
                self.model.add(*self._rows(new))
            if old:
                self.model.forget(*self._rows(old))
            if self._active_changed:
                self.model.set_inducing(self._inducing(), *self._rows(self.posterior))
        self._active_changed = False

    def _inducing(self) -> np.ndarray:
        """Inducing inputs: n_inducing of the active set's distinct inputs, spread out over the box.

        Farthest-point order from the member nearest the box centre (box-scaled distances), so a
        member joining or leaving changes few of them: ``set_inducing`` then recomputes only those.
        """
        S, A, _ = self._rows(self.active)
        X = np.unique(np.hstack([S, A]), axis=0)
        if len(X) <= self.config.n_inducing:
            return X
        lo, hi = self._model_inputs(self.lo[None])[0], self._model_inputs(self.hi[None])[0]
        C = (X - lo) / (hi - lo)
        picked = [int(np.argmin(np.sum((C - 0.5) ** 2, axis=1)))]
        d = np.sum((C - C[picked[0]]) ** 2, axis=1)
        while len(picked) < self.config.n_inducing:
            q = int(np.argmax(d))
            picked.append(q)
            d = np.minimum(d, np.sum((C - C[q]) ** 2, axis=1))
        return X[np.sort(picked)]

    def _update_model(self, report: CycleReport) -> None:
        t0 = time.perf_counter()
        # A fit that raises half-way can leave the GP inconsistent (new params, old factor), and
        # one can "succeed" with non-finite numbers: restore this copy of the last good model.
        last_good, was_fitted = copy.deepcopy(self.model), self.fitted
        posterior = (copy.copy(self.posterior), self._sparse, copy.copy(self._pending))
        try:
            if self.fitted and self.config.data == 'all':
                self._validate(self._pending, report)   # the model of the last cycle: not yet seen
            S, A, S1 = self._rows(self.active)   # after _validate: a detected change prunes the set
            refit = not self.fitted or self._since_refit >= self.config.refit_every
            if refit:
                if self.model is None:
                    self.model = self._new_model()
                # Restarts only when the set has grown by full_fit_growth since the last such fit
                # (at 4, 8, 16, ... points): a warm-only refit costs a fraction of one (bench_loop).
                full = not self.fitted or len(S) >= self.config.full_fit_growth * self._full_fit_size
                self.model.fit(S, A, S1, warm_only=not full)
                self._since_refit = 0
                if full:
                    self._full_fit_size = len(S)
                report.refit = True
                if not getattr(self.model.gp, 'last_fit_ok_', True):
                    # Every optimiser start failed: the GP kept its previous hyperparameters.
                    self.counts['optimiser_failed'] += 1
                    report.model_ok = False
                    report.reason = f'optimiser failed ({self.model.gp.fit_message_}); kept the last params'
            if self.config.data == 'all':
                self._sync_posterior(rebuild=refit)
                self._apply_guard()
            elif not refit:
                self.model.condition(S, A, S1)
            nll = -float(self.model.gp.log_marginal_likelihood())
            problem = _non_finite(self.model.gp, nll)
            if problem:
                raise FloatingPointError(f'non-finite {problem}')
            self.fitted = True
            report.nll = nll
        except Exception as exc:  # noqa: BLE001 -- any failure of the model keeps the last good one
            self.model, self.fitted = last_good, was_fitted
            self.posterior, self._sparse, self._pending = posterior
            self._since_refit = max(self._since_refit, self.config.refit_every)  # next: a full fit
            self._full_fit_size = 0
            report.model_ok = False
            report.reason = f'fit failed: {exc}; kept the last good model'
            self.counts['fit_failed'] += 1
        self.model_seq += 1
        report.fit_seconds = time.perf_counter() - t0

    def _new_model(self):
        c = self.config
        side = self._model_inputs(self.hi[None])[0] - self._model_inputs(self.lo[None])[0]
        length_floor = c.length_floor * side if c.length_floor > 0 else None
        gp_kwargs = dict(restarts=c.restarts, seed=c.seed, noise_floor=c.noise_floor,
                         length_floor=length_floor)
        model = PreviousActionModel if c.previous_action else DynamicsModel
        if c.model_output == 'residual':
            return model(self.n_states, c.n_actions, output='next', mean=LinearMean(*c.prior()), **gp_kwargs)
        return model(self.n_states, c.n_actions, output=c.model_output, **gp_kwargs)

    def _candidates(self) -> np.ndarray:
        u = self.rng.random((self.config.n_candidates, self.lo.size))
        return self.lo + u * (self.hi - self.lo)

    def _next_target(self, t: float, report: CycleReport) -> None:
        if not self.queue:
            self.queue = self._select(report)
        if self.queue:
            self.target, self.target_since = self.queue.pop(0), t
            self.model_seq += 1

    def _select(self, report: CycleReport) -> List[np.ndarray]:
        if not self.fitted:
            u = self.rng.random(self.lo.size)
            return [self.lo + u * (self.hi - self.lo)]
        cand = self._candidates()
        inputs = self._model_inputs(cand)   # a target holds its a*: a_prev = a*
        if self.config.rule == 'flight' and self.n_states == 2:
            A0, B0 = self.config.prior()
            acc = float(np.abs(B0[1]).max()) / self.config.dt   # nominal ḣ change per second at |a| = 1
            q, report.best_gain = flight_select(self.model.gp, inputs, self._last_state, acc,
                                                float(self.hi[1]), FLIGHT_T0)
            return [cand[q]]
        rule = None if self.config.rule in ('default', 'flight') else self.config.rule
        k = self.config.targets_per_cycle
        if rule == 'paper':   # the paper asks for the argmax of every output each round
            k *= self.n_states
        idx, gains = select(self.model.gp, inputs, k, rule=rule, rng=self.rng, return_gains=True)
        report.best_gain = float(np.max(gains)) if np.size(gains) else float('nan')
        if self.config.gain_threshold > 0 and report.best_gain < self.config.gain_threshold:
            self.converged, report.reason = True, 'best information gain below threshold'
            return []
        return [cand[i] for i in idx]

    def _hold(self) -> Publication:
        """Hover at the centre of the box, at the model's trim action, once no target is asked for.

        Without it a converged or capped learner went silent: the soak's controller then fell
        back to the safe command (8209 of 28800 states) and the blimp drifted out of the box.
        """
        if self._hold_pub is None:
            n = self.n_states
            s_c = (self.lo[:n] + self.hi[:n]) / 2
            a = np.linspace(self.lo[n:], self.hi[n:], 201)
            S = np.repeat(s_c[None], len(a), axis=0)
            mean = self.model.predict(S, a)[0] if self.fitted else self.config.nominal(S, a)
            trim = a[int(np.argmin(np.sum((mean - s_c) ** 2, axis=1)))]
            self.model_seq += 1
            self._hold_pub = self._publication(np.concatenate([s_c, trim]))
        return self._hold_pub

    def _publication(self, x: np.ndarray) -> Publication:
        s_star, a_star = x[:self.n_states], x[self.n_states:]
        A0, B0 = self.config.prior()
        if not self.fitted:
            return Publication(self.model_seq, s_star.copy(), a_star.copy(), A0, B0,
                               self.config.nominal(s_star, a_star))
        try:
            A, B, f = self.model.linearize(s_star, a_star)
        except Exception:  # noqa: BLE001 -- the nominal model below is always usable
            A, B, f = np.full_like(A0, np.nan), np.full_like(B0, np.nan), np.full(self.n_states, np.nan)
        if not np.all(np.isfinite(f)):
            self.counts['prediction_fallback'] += 1
            f = self.config.nominal(s_star, a_star)
        if not plausible(A, B, B0):
            # A few points can give the GP's derivatives the wrong sign (measured: K flipped and
            # the blimp flew to 12 m): steer with the nominal derivatives, keep the GP's f*.
            self.counts['jacobian_fallback'] += 1
            A, B = A0, B0
        return Publication(self.model_seq, s_star.copy(), a_star.copy(),
                           np.asarray(A), np.asarray(B), np.ravel(f))

    # --- persistence -------------------------------------------------------------------------

    def save(self, path) -> None:
        """Write the active set and the model's params to ``path`` (.npz, no pickle; atomic)."""
        arrays = {'format': np.array(FILE_FORMAT), 'model_seq': np.array(self.model_seq),
                  'model_output': np.array(self.config.model_output),
                  'previous_action': np.array(self.config.previous_action)}
        for prefix, rows in (('', self.active), ('post_', self.posterior)):
            S, A, S1 = self._rows(rows)
            t = np.array([tr.t for tr in rows], dtype=float).reshape(-1, 1)
            arrays.update({prefix + 't': t, prefix + 'S': S, prefix + 'A': A, prefix + 'S1': S1})
        # The detector's scale took minutes of flight to learn: a restored learner keeps it.
        arrays.update({'change_' + k: v for k, v in self._change.state().items()})
        if self._guarded():
            arrays['gp_weight'] = np.asarray(self.model.gp_weight)
            arrays['gp_mix'] = np.asarray(self.model.gp_mix)
        if self.fitted:   # the GP's own file, embedded: its exact posterior, not just its params
            gp_tmp = f'{path}.gp.tmp'
            self.model.gp.save(gp_tmp)
            with open(gp_tmp, 'rb') as f:
                arrays['gp'] = np.frombuffer(f.read(), dtype=np.uint8)
            os.remove(gp_tmp)
        tmp = f'{path}.tmp'
        with open(tmp, 'wb') as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)

    def _transitions(self, t, S, A, S1) -> List[Transition]:
        """Transitions of saved rows (``_rows``' layout: A holds [a_prev, a] with previous_action)."""
        m = self.config.n_actions
        if self.config.previous_action:
            return [Transition(float(t[i, 0]), S[i], A[i, m:], S1[i], a_prev=A[i, :m]) for i in range(len(S))]
        return [Transition(float(t[i, 0]), S[i], A[i], S1[i]) for i in range(len(S))]

    def restore(self, path) -> None:
        """Resume from a file written by :meth:`save`; ValueError if it is corrupt or foreign."""
        try:
            with np.load(path, allow_pickle=False) as f:
                data = {k: f[k] for k in f.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f'{path}: not a readable learner state ({exc})') from exc
        if str(data.get('format', '')) != FILE_FORMAT:
            raise ValueError(f'{path}: not a learner state file (expected {FILE_FORMAT})')
        saved = renamed_settings({k: str(data[k]) for k in ('model_output', 'target') if k in data})
        if saved.get('model_output') != self.config.model_output:
            raise ValueError(f'{path}: saved with model_output {saved.get("model_output")}, '
                             f'configured {self.config.model_output}')
        saved_prev = bool(data['previous_action']) if 'previous_action' in data else False
        if saved_prev != self.config.previous_action:
            raise ValueError(f'{path}: saved with previous_action {saved_prev}, '
                             f'configured {self.config.previous_action}')
        S, A, S1, t = data['S'], data['A'], data['S1'], data['t']
        if S.shape[1:] != (self.n_states,) and len(S):
            raise ValueError(f'{path}: states have {S.shape[1]} entries, expected {self.n_states}')
        self.active = self._transitions(t, S, A, S1)
        if 'post_S' in data:
            self.posterior = deque(self._transitions(*[data['post_' + k] for k in ('t', 'S', 'A', 'S1')]))
        change = {k[len('change_'):]: v for k, v in data.items() if k.startswith('change_')}
        if change:
            self._change.load_state(change)
        self.model_seq = int(data['model_seq'])
        if 'gp' in data:
            self.model = self._new_model()
            gp = MOGP.load(io.BytesIO(data['gp'].tobytes()))
            self.model.gp = gp
            if 'gp_weight' in data:
                self.model.gp_weight = data['gp_weight'].astype(float)
            if 'gp_mix' in data:
                self.model.gp_mix = data['gp_mix'].astype(float)
            self._sparse = gp.is_sparse
            self.fitted = True
        self.target, self.queue = None, []
