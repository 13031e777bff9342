"""The online learner's cycle (paper Algorithm 1 run online; docs/architecture.md §6), without ROS.

Between cycles the learner sees transitions (from ``transitions.TransitionPairer``); every
retrain period the node calls ``cycle(t)``, which admits to the active set (``active_set``) the
transition that reached the current target or came closest, and the new ones farthest from the
set; refits the hyperparameters every ``refit_every`` admissions (with restarts when the set grew
``full_fit_growth``-fold); conditions the posterior on every accepted transition of the last
``window``, exactly up to ``exact_max``, sparse beyond, and cross-validates it (``guard``; these
three: ``model_update.ModelUpdate``); picks
the next target among the viable candidates (``targets``, ``viable``); and returns what to
publish: x* = [s*, a*], the linearisation [A | B | f*] there and the action's ends (``linearise``).

Until ``n_initial`` points are in the active set there is no GP: targets are drawn at random
from the box (seeded) and the Jacobians are the nominal model's (``prior_A``, ``prior_B``), also
the GP's mean function with ``model_output='residual'``: a zero-mean GP's Jacobians at 4-10 points
drove the blimp out of its box (344 of 800 transitions), the nominal-mean model's kept it flying.
"""
from collections import Counter, deque
from dataclasses import fields
from typing import List, Optional

import numpy as np

from blimp_learning.gp import DynamicsModel
from blimp_learning.gp.validation import constant_columns
from blimp_learning.online import active_set, persist
from blimp_learning.online.change import ChangeDetector
from blimp_learning.online.config import RECONFIGURABLE, LearnerConfig
from blimp_learning.online.goals import Goal, goal_height, goal_rate, trim
from blimp_learning.online.health import Health
from blimp_learning.online.linearise import hover, model_predict, publication
from blimp_learning.online.model_update import CHANGE_KEEP, ModelUpdate
from blimp_learning.online.previous_action import model_inputs
from blimp_learning.online.reports import CycleReport, Publication
from blimp_learning.online.targets import first_target, select_targets, viable_mask
from blimp_learning.online.transitions import Transition, refusal, rows_of
from blimp_learning.online.viable import published_predict

__all__ = ['CHANGE_KEEP', 'OnlineLearner']


class OnlineLearner(ModelUpdate):
    """Active set, model and target queue of the online loop (thread-safe use: one caller).

    The model's update (refit, posterior, guard, change response) is ``ModelUpdate``'s.
    """

    def reconfigure(self, config: LearnerConfig) -> None:
        """Use ``config`` from the next cycle; ValueError naming a fixed setting it changes."""
        new = config.learner_settings().validate()
        for f in fields(LearnerConfig):
            if f.name not in RECONFIGURABLE and getattr(new, f.name) != getattr(self.config, f.name):
                raise ValueError(f'parameter {f.name}: fixed at start-up; restart the node to change it')
        self.config = new

    def __init__(self, config: LearnerConfig, model: Optional[DynamicsModel] = None,
                 retrain_period: float = 2.5):
        self.config = config.validate()
        self.retrain_period = retrain_period   # s between cycles: the 'flight' rule's T0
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
        self.reach_times: List[float] = []      # s from a target's publication to the transition reaching it
        self.health = Health()                  # whether it is learning (what it says at ERROR)
        self.posterior: deque = deque()         # transitions the posterior is conditioned on
        self.pending: deque = deque(maxlen=config.window)   # observed, not yet in the posterior
        self.sparse = False                     # the posterior is the sparse one
        self._active_changed = False            # inducing inputs to move at the next update
        self.change = ChangeDetector(self.n_states, np.inf)   # its threshold: change_threshold, at each use
        self.since_refit = 0                    # admissions since the last refit
        self._full_fit_size = 0   # active-set size at the last fit with restarts (0: none yet)
        self._hold_pub: Optional[Publication] = None
        self._last_state = np.zeros(self.n_states)   # where the blimp is: the newest s'
        self.held_out_vs_nominal = ()   # the guard's held-out squared error ÷ the nominal's, per output
        self.goal: Optional[Goal] = None        # the operator's goal height, while one holds (online.goals)
        self.trim = float('nan')                # the action holding the goal by the published model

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
        refused = refusal(tr, self.lo, self.hi, self.config.n_actions, self.config.previous_action)
        if refused:
            self.counts[refused] += 1
            return
        self.buffer.append(tr)
        self.pending.append(tr)
        self._last_state = tr.s_next
        if self.target is None:
            return
        d = self._distance(tr.x)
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
        self._expire_goal(t, report)
        added = self._collect(t)
        if self.config.data == 'all':
            added = self._cover() or added
        fresh = self.config.data == 'all' and bool(self.pending)   # new transitions to condition on
        if self.config.learning and len(self.active) >= self.config.n_initial and (added or fresh) \
                and (self.fitted or self._inputs_vary(report)):
            self._update_model(report)
        if self.config.data == 'active':
            self.pending.clear()
        report.active_set_size = len(self.active)
        report.n_posterior = len(self.posterior) if self.config.data == 'all' else len(self.active)
        report.sparse = self.sparse
        if self.guarded():
            report.set_guard(self.model.gp_weight, self.model.gp_mix)
            report.held_out_vs_nominal = tuple(float(e) for e in self.held_out_vs_nominal)
        if self.goal is not None:   # learning goes on above; the goal, not a target, is flown
            pub = self._goal_publication(t)
            report.mode, report.goal_h, report.trim = 'goal', self.goal.h, self.trim
        else:
            pub = self._explore(t, report)
        report.counts = self.counts.copy()
        report.problem = self.health.problem()
        report.held_out_rmse, report.nominal_held_out_rmse = self.health.held_out
        return pub, report

    def _inputs_vary(self, report: CycleReport) -> bool:
        """Whether every input varies over the active set, which a first fit needs (else: why not, counted).

        A flight's first transitions may all have one command (the safe command before any model,
        or a saturated run-up): the GP cannot scale a constant input, so the first fit waits. A
        wait is no failed fit, but the learner's health counts it: one that lasts says it cannot learn.
        """
        S, A, _ = self.rows(self.active)
        const = constant_columns(np.hstack([S, A]))
        if const.size:
            self.counts['waiting_varied_inputs'] += 1
            report.reason = f'first fit waits: input column(s) {const.tolist()} constant in the active set'
            self.health.record('fit', True, report.reason)
        return not const.size

    def _explore(self, t: float, report: CycleReport) -> Optional[Publication]:
        """The exploration target's publication (a new target if due), the hover once converged."""
        if self.target is not None and self.fitted and not viable_mask(
                published_predict(self.model), self.config, self.target[None], self.lo, self.hi)[0]:
            self.counts['unviable_dropped'] += 1   # the model learned the blimp cannot stop from it
            self.target, self.best, self.best_dist, self.reached_best = None, None, np.inf, False
        if self.target is None and not self.converged:
            try:
                self._next_target(t, report)
                self.health.record('select', False)
            except Exception as exc:  # noqa: BLE001 -- a scoring failure must not stop the loop
                self.queue = []
                self.counts['select_failed'] += 1
                report.model_ok, report.reason = False, f'target selection failed: {exc!r}'
                self.health.record('select', True, report.reason)
        report.converged = self.converged
        if self.target is None:
            return self._hold() if self.converged else None
        return self._publication(self.target)

    def _collect(self, t: float) -> bool:
        """Admit the transition that reached (or came closest to) the target (unless a coverage pick)."""
        if self.target is None:
            return False
        timed_out = t - self.target_since >= self.config.target_timeout
        if not (self.reached_best or timed_out):
            return False
        self.counts['reached' if self.reached_best else 'abandoned'] += 1
        tr = self.best
        if self.reached_best:
            self.reach_times.append(tr.t - self.target_since)
        self.target, self.best, self.best_dist, self.reached_best = None, None, np.inf, False
        return tr is not None and self._admit(tr)

    def _cover(self) -> bool:
        """Admit the new transitions farthest from the active set (coverage of box and time)."""
        picked = False
        for _ in range(self.config.coverage_per_cycle):
            tr = active_set.farthest_new(self.pending, self.active, self.lo, self.hi)
            if tr is None:
                break
            picked = self._admit(tr) or picked
        return picked

    def _admit(self, tr: Transition) -> bool:
        """Admit ``tr`` to the active set; False (nothing changes) if it is a member already."""
        outcome = active_set.admit(self.active, tr, self.config.max_active, self.lo, self.hi)
        if outcome == 'member':
            return False
        if outcome == 'replaced':
            self.counts['replaced'] += 1
        self.since_refit += 1
        self._active_changed = True
        return True

    def rows(self, transitions):
        """(S (N, n), A (N, m), S' (N, n)) of transitions; A (N, 2m) = [a_prev, a] with previous_action."""
        return rows_of(transitions, self.n_states, self.config.n_actions, self.config.previous_action)

    def model_inputs(self, X: np.ndarray) -> np.ndarray:
        """The model's inputs at state-actions X (N, n + m): [s, a_prev, a] with a_prev = a held."""
        return model_inputs(X, self.n_states, self.config.n_actions, self.config.previous_action)

    def _next_target(self, t: float, report: CycleReport) -> None:
        if self.queue and self.fitted:   # picked by an older model: still viable by this one?
            ok = viable_mask(published_predict(self.model), self.config, np.array(self.queue), self.lo,
                             self.hi)
            self.queue = [x for x, keep in zip(self.queue, ok, strict=True) if keep]
        if not self.queue:
            self.queue = self._select(report)
        if self.queue:
            self.target, self.target_since = self.queue.pop(0), t
            self.model_seq += 1

    def _select(self, report: CycleReport) -> List[np.ndarray]:
        if not self.fitted:
            return [first_target(self.rng, self.config, self.lo, self.hi)]
        targets, self.converged = select_targets(
            self.model.gp, published_predict(self.model), self.config, self.rng, self.lo, self.hi,
            self.model_inputs, self._last_state, report, self.retrain_period)
        if not targets and not self.converged:   # nothing viable: hover at the centre meanwhile
            self.counts['no_viable_target'] += 1
            targets = [hover(self.model, self.steers(), self.config, self.lo, self.hi)]
        return targets

    def _hold(self) -> Publication:
        """Hover at the centre of the box, at the model's trim action (``linearise.hover``)."""
        if self._hold_pub is None:
            self.model_seq += 1
            x = hover(self.model, self.steers(), self.config, self.lo, self.hi)
            self._hold_pub = self._publication(x)
        return self._hold_pub

    def _publication(self, x: np.ndarray) -> Publication:
        return publication(self.model_seq, self.model, self.steers(), self.config, x, self.lo, self.hi,
                           self.counts)

    def steers(self) -> bool:
        """Whether the learned model is published (fitted, and ``learning`` on), else the nominal one."""
        return self.fitted and self.config.learning

    # --- goals (online.goals) ----------------------------------------------------------------

    def set_goal(self, z: float, t: float) -> tuple:
        """The operator asks for height z at time t: (Publication at the goal or None, warning or '').

        z is clipped to the box's h range (the warning says so); NaN cancels the goal (None). A
        new goal drops the exploration target; the same height again only renews the goal's time
        (``goal_timeout`` counts from its newest message). A goal streamed (messages at most
        ``goals.GOAL_RATE_GAP`` apart, moving at most ``GOAL_MAX_RATE``) is a goal moving at its rate.
        """
        h, warning = goal_height(z, float(self.lo[0]), float(self.hi[0]))
        if h is None:
            if self.goal is not None:
                self.counts['goals_cancelled'] += 1
            self.goal = None
            return None, warning
        if self.goal is None or self.goal.h != h:
            self.counts['goals'] += 1
            self.model_seq += 1   # a new target for the controller
            self.queue, self.target, self.best = [], None, None
            self.best_dist, self.reached_best = np.inf, False
        self.goal = Goal(h, float(z), t, goal_rate(self.goal, h, t))
        return self._goal_publication(t), warning

    def _expire_goal(self, t: float, report: CycleReport) -> None:
        timeout = self.config.goal_timeout
        if self.goal is not None and t < self.goal.since:
            self.goal.since = t   # the clock went back (a sim reset): time the goal from now
        if self.goal is not None and timeout > 0 and t - self.goal.since >= timeout:
            self.counts['goals_timed_out'] += 1
            report.reason = f'goal {self.goal.h:g} m timed out ({timeout:g} s after its last message)'
            self.goal = None

    def _goal_publication(self, t: float) -> Publication:
        """The linearisation at the goal's steady motion [h_g, ḣ_g, trim] at t (at rest: ḣ_g = 0).

        The trim holds ḣ_g at h_g by the published model (``goals.trim``).
        """
        n = self.n_states
        h, rate = self.goal.at(t)
        s_goal = np.zeros(n)
        s_goal[0] = min(max(h, float(self.lo[0])), float(self.hi[0]))
        s_goal[1] = rate if s_goal[0] == h else 0.0   # a goal moved to the box's edge stops there
        a = trim(model_predict(self.model, self.steers(), self.config), s_goal[0], self.lo[n], self.hi[n],
                 s_goal[1])
        if not np.isfinite(a):   # a non-finite prediction: the nominal model's trim
            self.counts['trim_fallback'] += 1
            a = trim(model_predict(None, False, self.config), s_goal[0], self.lo[n], self.hi[n], s_goal[1])
        self.trim = float(a)
        return self._publication(np.concatenate([s_goal, [self.trim]]))

    # --- persistence -------------------------------------------------------------------------

    def save(self, path) -> None:
        """Write the active set and the model's params to ``path`` (``persist.save``)."""
        persist.save(self, path)

    def restore(self, path) -> None:
        """Resume from a file written by :meth:`save`; ValueError if it is corrupt or foreign."""
        persist.restore(self, path)
