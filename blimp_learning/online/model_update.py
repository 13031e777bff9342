"""The online learner's model update each cycle (docs/architecture.md §6, steps 2-4), without ROS.

``ModelUpdate`` is the half of ``learner.OnlineLearner`` that keeps the model: it scores the new
transitions for the change detector (``change``) and, on a change, keeps only what was flown
since; refits the hyperparameters on the active set every ``refit_every`` admissions (with
restarts when the set grew ``full_fit_growth``-fold); conditions the posterior on the window of
accepted transitions, exactly up to ``exact_max``, sparse beyond; cross-validates it (``guard``);
and restores the last good model when any of it fails. The learner's other half (intake,
admission, targets, publication) is in ``learner.py``; both share the learner's attributes.
"""
import copy
import time
from collections import deque

import numpy as np

from blimp_learning.gp import DynamicsModel, LinearMean
from blimp_learning.gp.validation import non_finite_state
from blimp_learning.online import active_set
from blimp_learning.online.change import standardised_errors
from blimp_learning.online.guard import GUARD_WINDOW, cross_validate
from blimp_learning.online.previous_action import PreviousActionModel
from blimp_learning.online.reports import CycleReport

# After a detected change the model keeps at least CHANGE_KEEP transitions: those flown since it
# began (the detector's onset), or the newest CHANGE_KEEP if that is fewer.
CHANGE_KEEP = 40


class ModelUpdate:
    """The model's update of one cycle, a base of ``OnlineLearner`` (its attributes, set there)."""

    def exact_reference(self):
        """The model conditioned exactly on every buffered transition, hyperparameters and guard kept.

        What the learner would publish with no budget: the reference of docs/architecture.md §7.
        """
        ref = copy.deepcopy(self.model)
        ref.condition(*self.rows(self.buffer))
        return ref

    def _score_change(self, rows, report: CycleReport) -> None:
        """Score transitions not yet in the model: the change detector's evidence."""
        if not rows:
            return
        self.change.threshold = self.config.change_threshold or np.inf
        skipped = self.change.skipped
        changed = self.change.update(standardised_errors(self.model, *self.rows(rows)))
        if self.change.skipped > skipped:
            self.counts['change_skipped'] += self.change.skipped - skipped   # a non-finite prediction
        report.change_statistic = self.change.statistic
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
        keep = max(CHANGE_KEEP, self.change.seen - self.change.onset)
        report.reason = (f'change detected (CUSUM over {self.config.change_threshold:g}); '
                         f'keeping the newest {keep}')
        recent = (list(self.posterior) + list(self.pending))[-keep:]
        self.posterior, self.pending = deque(), deque(recent, maxlen=self.config.window)
        self.active = active_set.keep_since(self.active, recent, 2 * self.config.n_initial, keep)
        self._active_changed = True
        self.queue, self.target, self.best, self.best_dist, self.reached_best = [], None, None, np.inf, False

    def guarded(self) -> bool:
        """Whether the model has a mean function for the guard to fall back to."""
        return getattr(self.model, 'mean', None) is not None

    def _cross_validate(self, report: CycleReport) -> None:
        """The guard's weights (§5) and the held-out check (``health``) of the model's newest data.

        One cross-validation of the posterior's newest GUARD_WINDOW transitions (or active set's).
        """
        c = self.config
        S, A, S1 = self.rows(list(self.posterior if c.data == 'all' else self.active)[-GUARD_WINDOW:])
        nominal = self.model.mean(S, A) if self.guarded() else c.nominal(S, A[:, -c.n_actions:])
        guard = c.guard and self.guarded() and c.data == 'all'
        self.model.gp_weight, self.model.gp_mix, errors = cross_validate(
            self.model, S, A, S1, nominal, *((c.prior()[1], c.guard_z) if guard else ()))
        if errors is not None:
            self.health.check(*errors)
            self.held_out_vs_nominal = (errors[0] / errors[1]) ** 2   # squared error, per output

    def _sync_posterior(self, rebuild: bool) -> None:
        """Condition on the new transitions, forget those past the window, move inducing inputs."""
        c = self.config
        new, self.pending = list(self.pending), deque(maxlen=c.window)
        self.posterior.extend(new)
        old = [self.posterior.popleft() for _ in range(max(0, len(self.posterior) - c.window))]
        if len(self.posterior) <= c.exact_max:
            self.model.condition(*self.rows(self.posterior))
            self.sparse = False
        elif rebuild or not self.sparse:
            self.model.condition(*self.rows(self.posterior), inducing=self._inducing())
            self.sparse = True
        else:
            if new:
                self.model.add(*self.rows(new))
            if old:
                self.model.forget(*self.rows(old))
            if self._active_changed:
                self.model.set_inducing(self._inducing(), *self.rows(self.posterior))
        self._active_changed = False

    def _inducing(self) -> np.ndarray:
        """Inducing inputs: n_inducing of the active set's distinct inputs, spread out over the box."""
        S, A, _ = self.rows(self.active)
        return active_set.spread(np.hstack([S, A]), self.model_inputs(self.lo[None])[0],
                                 self.model_inputs(self.hi[None])[0], self.config.n_inducing)

    def _update_model(self, report: CycleReport) -> None:
        t0 = time.perf_counter()
        # A fit that raises half-way can leave the GP inconsistent (new params, old factor), and
        # one can "succeed" with non-finite numbers: restore this copy of the last good model.
        last_good, was_fitted = copy.deepcopy(self.model), self.fitted
        posterior = (copy.copy(self.posterior), self.sparse, copy.copy(self.pending))
        try:
            if self.fitted and self.config.data == 'all':
                self._score_change(self.pending, report)   # the model of the last cycle: not yet seen
            S, A, S1 = self.rows(self.active)   # after _score_change: a detected change prunes the set
            refit = not self.fitted or self.since_refit >= self.config.refit_every
            if refit:
                if self.model is None:
                    self.model = self.new_model()
                # Restarts only when the set has grown by full_fit_growth since the last such fit
                # (at 4, 8, 16, ... points): a warm-only refit costs a fraction of one (bench_loop).
                full = not self.fitted or len(S) >= self.config.full_fit_growth * self._full_fit_size
                self.model.fit(S, A, S1, warm_only=not full)
                self.since_refit = 0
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
            elif not refit:
                self.model.condition(S, A, S1)
            self._cross_validate(report)
            nll = -float(self.model.gp.log_marginal_likelihood())
            problem = non_finite_state(self.model.gp, nll)
            if problem:
                raise FloatingPointError(f'non-finite {problem}')
            self.fitted = True
            report.nll = nll
            self.health.record('fit', not report.model_ok, report.reason)
        except Exception as exc:  # noqa: BLE001 -- any failure of the model keeps the last good one
            self.model, self.fitted = last_good, was_fitted
            self.posterior, self.sparse, self.pending = posterior
            self.since_refit = max(self.since_refit, self.config.refit_every)  # next: a full fit
            self._full_fit_size = 0
            report.model_ok = False
            report.reason = f'fit failed: {exc}; kept the last good model'
            self.counts['fit_failed'] += 1
            self.health.record('fit', True, report.reason)
        self.model_seq += 1
        report.fit_seconds = time.perf_counter() - t0

    def new_model(self):
        """A new, unfitted dynamics model of these settings."""
        c = self.config
        side = self.model_inputs(self.hi[None])[0] - self.model_inputs(self.lo[None])[0]
        length_floor = c.length_floor * side if c.length_floor > 0 else None
        ceiling = np.where(np.arange(side.size) >= self.n_states, c.action_length_ceiling * side, np.inf)
        gp_kwargs = dict(restarts=c.restarts, seed=c.seed, noise_floor=c.noise_floor,
                         length_floor=length_floor, amplitude_floor=c.amplitude_floor or None,
                         length_ceiling=ceiling if c.action_length_ceiling > 0 else None)
        model = PreviousActionModel if c.previous_action else DynamicsModel
        if c.model_output == 'residual':
            return model(self.n_states, c.n_actions, output='next', mean=LinearMean(*c.prior()), **gp_kwargs)
        return model(self.n_states, c.n_actions, output=c.model_output, **gp_kwargs)

