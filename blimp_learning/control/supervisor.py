"""Supervision of the LQR tracker: which model to use, and when to give the safe command.

The learner publishes a target and the Jacobians at it as two messages; the supervisor keeps
the latest few of each by model_seq, pairs the two of one publication (same model_seq and same
stamp), hands the pair to an ``LQRTracker`` and, per state, returns the tracker's action or the
safe command with the reason in ``fallback``:

* ``no_model``: nothing paired yet (or the intrusion of a second learner made it forget);
* ``rejected_model``: the last pair was not trackable (``ModelRejected``);
* ``dt_mismatch``: the node refused Jacobians of another dt than its own;
* ``stale_model``: the paired model is older than ``model_timeout`` on the caller's clock;
* ``non_finite_command``: the law overflowed (a far-off state);
* any reason the caller passes (e.g. more than one state source).

The last paired law stays in use, with no new publication, until it goes stale. No rclpy: the
controller node and the numpy closed loop (``loop.ClosedLoop``) both run this.
"""
from collections import Counter, OrderedDict
from typing import Callable, Optional

import numpy as np

from blimp_learning.control.lqr import LQRTracker, ModelRejected

#: Unpaired messages kept per kind, and recently paired model_seqs remembered (so a dropped
#: message that was used is not counted as unpaired).
STORE_SIZE, PAIRED_SIZE = 8, 16


def _no_warning(kind: str, text: str) -> None:
    pass


class Supervisor:
    """Pairs the learner's publications, ages the model, gives the action or the safe command.

    Parameters
    ----------
    tracker : the LQRTracker the paired models are set on.
    x_lo, x_hi : (n+m,) box of the state-action; a target outside it is rejected.
    safe_command : the action while there is no usable model.
    model_timeout : [s] a paired model older than this (by its stamp) is stale.
    warn : ``warn(kind, text)`` for each rejection and fallback (the node rate-limits them).

    """

    def __init__(self, tracker: LQRTracker, x_lo, x_hi, safe_command: float, model_timeout: float,
                 warn: Callable[[str, str], None] = _no_warning):
        self.counts: Counter = Counter()
        self.warn = warn
        self._targets: OrderedDict = OrderedDict()     # model_seq -> (t, s*, a*)
        self._jacobians: OrderedDict = OrderedDict()   # model_seq -> (t, A, B, f, f_ends, braking)
        self._paired: OrderedDict = OrderedDict()      # model_seqs that were paired (recent)
        self.model_seq: Optional[int] = None
        self.model_stamp: Optional[float] = None
        self.fallback = 'no_model'
        self.was_reached = False
        self.configure(tracker, x_lo, x_hi, safe_command, model_timeout)

    def configure(self, tracker: LQRTracker, x_lo, x_hi, safe_command: float, model_timeout: float) -> None:
        """New settings; the current model is paired again on the new tracker."""
        self.tracker = tracker
        self.lo, self.hi = np.asarray(x_lo, dtype=float), np.asarray(x_hi, dtype=float)
        self.safe_command = float(safe_command)
        self.model_timeout = float(model_timeout)
        if self.model_seq is not None:
            self._try_pair(self.model_seq)

    def reject(self, kind: str, exc) -> None:
        """Count and report one input of ``kind`` that broke the contract."""
        self.counts[f'rejected_{kind}'] += 1
        self.warn(kind, str(exc))

    def forget(self) -> None:
        """Drop every stored publication and the model (they may be another learner's)."""
        self._targets.clear()
        self._jacobians.clear()
        self.model_seq, self.model_stamp = None, None

    # --- the learner's publications ------------------------------------------------------------

    def on_target(self, t: float, seq: int, s_star, a_star) -> None:
        """Keep a target under its model_seq and try to pair it; one outside the box is rejected."""
        x = np.concatenate([s_star, a_star])
        if np.any(x < self.lo) or np.any(x > self.hi):
            self.reject('target', f'target {x.round(3).tolist()} outside the box')
            return
        self._remember(self._targets, seq, (t, s_star, a_star), 'target')
        self._try_pair(seq)

    def on_jacobians(self, t: float, seq: int, A, B, f, f_ends=None, braking=None) -> None:
        """Keep the Jacobians under their model_seq and try to pair them with a target.

        ``f_ends`` and ``braking``: the action's ends, if the learner published them (the MPC's).
        """
        self._remember(self._jacobians, seq, (t, A, B, f, f_ends, braking), 'jacobians')
        self._try_pair(seq)

    def _remember(self, store: OrderedDict, seq: int, value, kind: str) -> None:
        """Keep the latest STORE_SIZE per kind; one dropped unpaired (its seq never matched) is counted."""
        store[seq] = value
        store.move_to_end(seq)
        while len(store) > STORE_SIZE:
            old, _ = store.popitem(last=False)
            if old not in self._paired:
                self.counts[f'unpaired_{kind}'] += 1
                self.warn(f'unpaired_{kind}', f'model_seq {old} never matched a '
                          f'{"target" if kind == "jacobians" else "Jacobian"}: dropped unused')

    def _try_pair(self, seq: int) -> None:
        """Use target and Jacobians of one publication: the same model_seq and the same stamp.

        The stamp matters when a learner restarts from a saved state: its model_seqs start
        again from the saved one, and the old learner's Jacobians of that seq must not meet
        the new learner's target.
        """
        if seq not in self._targets or seq not in self._jacobians:
            return
        t_target, s_star, a_star = self._targets[seq]
        t, A, B, f, f_ends, braking = self._jacobians[seq]
        if t != t_target:
            return
        self._paired[seq] = True
        self._paired.move_to_end(seq)
        while len(self._paired) > PAIRED_SIZE:
            self._paired.popitem(last=False)
        try:
            self.tracker.set_model(A, B, f, s_star, a_star, f_ends, braking)
        except ModelRejected as exc:
            self.reject('model', exc)
            self.model_seq, self.fallback = None, 'rejected_model'
            return
        if seq != self.model_seq:          # a re-publication of the same target keeps its state
            self.was_reached = False
        self.model_seq, self.model_stamp = seq, t

    # --- one command per state -----------------------------------------------------------------

    def command(self, now: float, s, problem: str = '') -> np.ndarray:
        """The action for state s at clock time ``now``, or the safe command (reason in ``fallback``).

        ``problem``: a reason from outside the model (e.g. two state sources) to give the safe
        command; '' for none.
        """
        if self.model_stamp is not None and now < self.model_stamp:
            # The clock went back past the model's stamp (a sim reset, a replay): age it from now,
            # or a dead learner's model would look fresh until the clock caught up.
            self.model_stamp = now
        if problem:
            self.fallback = problem
        elif self.tracker.law is None or self.model_seq is None:
            kept = ('rejected_model', 'dt_mismatch')   # why the model went, until a new one pairs
            self.fallback = self.fallback if self.fallback in kept else 'no_model'
        elif now - self.model_stamp > self.model_timeout:
            self.fallback = 'stale_model'
        else:
            a, reached = self.tracker.command(s)
            if np.all(np.isfinite(a)):
                self.fallback = ''
                if reached and not self.was_reached:
                    self.counts['targets_reached'] += 1
                self.was_reached = self.was_reached or reached
                return a
            self.fallback = 'non_finite_command'   # a far-off state overflowed the law
        self.counts[f'fallback_{self.fallback}'] += 1
        self.warn(self.fallback, f'publishing the safe command {self.safe_command}')
        return np.array([self.safe_command])
