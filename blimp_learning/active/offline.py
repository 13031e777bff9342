"""The offline active learner: Algorithm 1 of the paper without the robot (docs/architecture.md §5, §6).

The learner picks state-actions from a candidate set, observes their next states (from a
simulator, or from a pool of recorded transitions aligned with the candidates), conditions
the model on them, refits the hyperparameters every ``refit_every`` points (the paper: after
4 points; in between ``add`` with the params held) and stops when the best information gain
is below a threshold or the budget of training points is spent. No LQR: offline, a picked
state-action is observed exactly where it was asked for.
"""
import time
from typing import Callable, Dict, Optional, Sequence, Tuple, Union

import numpy as np

from blimp_learning.evaluation.metrics import rms_error

from .gain import information_gain
from .select import select

Observer = Callable[[np.ndarray, np.random.Generator], np.ndarray]


class ActiveLearner:
    """Algorithm 1 over a fixed candidate set.

    model: an unfitted DynamicsModel (n_state outputs over D = n_state + n_action inputs).
    candidates: (N, D) state-actions to choose from; a picked one is not offered again.
    observe: a callable ``observe(X (k, D), rng) -> S_next (k, n_state)`` (a noisy simulator),
        or an (N, n_state) array of recorded next states aligned with ``candidates`` (a pool).
    rule: a selection rule of :func:`select` (None = the default rule).
    batch: points picked per iteration (greedy, conditioned); None = n_state for the paper
        rule (one argmax per output, as the paper) and 1 otherwise.
    refit_every: full hyperparameter refit after this many added points, else ``add``.
    refit_at: training-set sizes at which to refit instead (the first iteration reaching each
        size refits, e.g. (8, 16, 32): a doubling schedule); overrides refit_every.
    threshold: stop when max Δ_i(x) over the remaining candidates falls below it (nats).
    budget: stop at this many training points (initial ones included).
    test_sets: {name: (X (T, D), S_true (T, n_state))}, scored after every iteration;
        S_true is the noise-free next state.
    seed: drives the rule's randomness and the observation noise.
    """

    def __init__(self, model, candidates, observe: Union[Observer, np.ndarray], rule: Optional[str] = None,
                 batch: Optional[int] = None, refit_every: int = 4, refit_at: Optional[Sequence[int]] = None,
                 threshold: Optional[float] = None,
                 budget: int = 56, test_sets: Optional[Dict[str, Tuple[np.ndarray, np.ndarray]]] = None,
                 seed: int = 0, ref_size: int = 200):
        self.model = model
        self.candidates = np.asarray(candidates, dtype=float)
        if self.candidates.ndim != 2:
            raise ValueError(f'candidates must be (N, D), got shape {self.candidates.shape}')
        self.pool = None if callable(observe) else np.asarray(observe, dtype=float)
        if self.pool is not None and self.pool.shape != (len(self.candidates), model.n_state):
            raise ValueError(f'a pool of next states must be ({len(self.candidates)}, {model.n_state}) '
                             f'like the candidates, got {self.pool.shape}')
        self.observe = observe
        self.rule = rule
        self.batch = batch if batch is not None else (model.n_state if rule == 'paper' else 1)
        if self.batch < 1 or refit_every < 1:
            raise ValueError(f'batch and refit_every must be at least 1, got {self.batch}, {refit_every}')
        self.refit_every = int(refit_every)
        self.refit_at = None if refit_at is None else sorted(int(n) for n in refit_at)
        self.threshold = threshold
        self.budget = int(budget)
        self.test_sets = dict(test_sets or {})
        self.seed = int(seed)
        self.ref_size = int(ref_size)

    def _fit(self, refit: bool) -> float:
        n = self.model.n_state
        S, A, S_next = self.X_[:, :n], self.X_[:, n:], self.Y_
        t0 = time.perf_counter()
        if refit:
            self.model.fit(S, A, S_next)
        else:
            k = len(self.X_) - len(self.model.gp.X_)
            self.model.add(S[-k:], A[-k:], S_next[-k:])
        return time.perf_counter() - t0

    def rmse(self) -> Dict[str, np.ndarray]:
        """{test name: RMSE per output (n_state,)} of the predicted mean against S_true."""
        n = self.model.n_state
        out = {}
        for name, (X, S_true) in self.test_sets.items():
            out[name] = rms_error(self.model.predict(X[:, :n], X[:, n:])[0], S_true)
        return out

    def _record(self, max_gain: float, fit_time: float, refit: bool) -> dict:
        rec = {'n_points': len(self.X_), 'max_gain': max_gain, 'fit_time': fit_time, 'refit': refit,
               'rmse': self.rmse()}
        self.history.append(rec)
        return rec

    def _max_gain(self) -> float:
        free = self.candidates[self.available_]
        return float(np.max(information_gain(self.model, free))) if len(free) else 0.0

    def run(self, X0, S_next0) -> list:
        """Learn from initial points X0 (n0, D) → S_next0 (n0, n_state) to a stop; the history.

        Each history entry (one per iteration, the first before any pick): n_points,
        max_gain (max Δ_i(x) over the remaining candidates, before that iteration's picks),
        fit_time [s] of the refit or add that produced the model, refit (bool) and
        rmse {test name: (n_state,)}. ``stop_reason`` is 'budget', 'threshold' or 'exhausted'.
        """
        rng = np.random.default_rng(self.seed)
        self.X_ = np.asarray(X0, dtype=float).copy()
        self.Y_ = np.asarray(S_next0, dtype=float).copy()
        self.available_ = np.ones(len(self.candidates), dtype=bool)
        self.picked_ = []
        self.history = []
        fit_time = self._fit(refit=True)
        since_refit, refit = 0, True
        while True:
            max_gain = self._max_gain()
            self._record(max_gain, fit_time, refit)
            if len(self.X_) >= self.budget:
                self.stop_reason = 'budget'
                break
            if self.threshold is not None and max_gain < self.threshold:
                self.stop_reason = 'threshold'
                break
            free = np.flatnonzero(self.available_)
            k = min(self.batch, self.budget - len(self.X_), len(free))
            if k == 0:
                self.stop_reason = 'exhausted'
                break
            idx = free[select(self.model, self.candidates[free], k, rule=self.rule, rng=rng,
                              ref_size=self.ref_size)]
            X_new = self.candidates[idx]
            Y_new = self.pool[idx] if self.pool is not None else np.asarray(self.observe(X_new, rng))
            self.available_[idx] = False
            self.picked_.extend(int(i) for i in idx)
            self.X_ = np.vstack([self.X_, X_new])
            self.Y_ = np.vstack([self.Y_, Y_new])
            since_refit += k
            if self.refit_at is None:
                refit = since_refit >= self.refit_every
            else:       # a scheduled size was reached by this iteration's points
                refit = any(len(self.X_) - k < n <= len(self.X_) for n in self.refit_at)
            if refit:
                since_refit = 0
            fit_time = self._fit(refit)
        return self.history
