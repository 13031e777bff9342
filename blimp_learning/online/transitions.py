"""Pairing consecutive states with the command applied between them (zero-order hold).

A transition is (t, s, a, s'): state s at time t, the command a held until the next state s'
one period later. The pairer rejects and counts what cannot be a clean transition; a clock
going backwards (a sim restart, a replayed bag) or a gap resets the pairing so that no
transition spans it. A transition also carries ``a_prev``, the command held over the period
that ended at s (it moves a lagging motor's thrust), when that period was a clean one and None
otherwise: after a gap, a reset or a bad state no previous command is made up.

The pairer also measures the stream's period (the median of the last PERIOD_WINDOW), and
refuses every pair while it disagrees with ``dt`` by more than STREAM_TOLERANCE: a sim at
0.2 s against a learner at 0.25 s sits on the edge of the 20 % per-pair tolerance, where
float rounding accepted 276 pairs and rejected 225, and the model learnt 0.2 s steps
labelled 0.25 s.
"""
from collections import Counter, deque
from dataclasses import dataclass
from functools import cached_property
from typing import List, Optional

import numpy as np

PERIOD_WINDOW = 16       # periods in the median (4 s at 4 Hz): one gap or a late state does not move it
MIN_PERIODS = 4          # periods before the stream's period is judged
STREAM_TOLERANCE = 0.05  # relative: a driver's jitter moves the median far less
CONTACT_MATCH = 1e-6     # s: a contact's stamp is its state's, exactly (ns integers as float seconds)


@dataclass(frozen=True)
class Transition:
    """One observed step: x = [s, a] → s_next; a_prev the command of the period before (or None)."""

    t: float
    s: np.ndarray
    a: np.ndarray
    s_next: np.ndarray
    a_prev: Optional[np.ndarray] = None

    @cached_property
    def x(self) -> np.ndarray:
        """The state-action input [s, a] (made once: the active set's distances ask for it often)."""
        return np.concatenate([self.s, self.a])


class TransitionPairer:
    """Turns a stream of states and commands into transitions.

    Parameters
    ----------
    dt : the nominal state period [s].
    dt_tolerance : relative tolerance on the period; a pair further off is rejected.
    x_lo, x_hi : (n + m,) box of accepted state-actions [s, a]; a transition whose x or s'
        leaves it is rejected.
    n_actions : size of the command vector.

    ``rejected`` counts rejections by reason: ``non_finite``, ``outside_box``, ``period``,
    ``stream_period`` (every pair while ``period_error`` is set), ``time_backwards``,
    ``no_command``, ``bad_command``, ``wall_contact`` (a contact in the period, ``on_contact``:
    not the free dynamics); ``late_contact`` counts contacts heard after their state.

    """

    def __init__(self, dt: float, dt_tolerance: float, x_lo, x_hi, n_actions: int = 1):
        if not dt > 0:
            raise ValueError(f'dt must be positive, got {dt}')
        if not dt_tolerance > 0:
            raise ValueError(f'dt_tolerance must be positive, got {dt_tolerance}')
        self.dt, self.dt_tolerance = float(dt), float(dt_tolerance)
        self.x_lo, self.x_hi = np.asarray(x_lo, dtype=float), np.asarray(x_hi, dtype=float)
        if self.x_lo.shape != self.x_hi.shape or np.any(self.x_lo >= self.x_hi):
            raise ValueError('box: every lower bound must be below its upper bound')
        self.n_actions = n_actions
        self.n_states = self.x_lo.size - n_actions
        self.rejected: Counter = Counter()
        self.accepted = 0
        self._last: Optional[tuple] = None   # (t, s) of the previous state
        self._a: Optional[np.ndarray] = None  # the command currently held
        self._a_prev: Optional[np.ndarray] = None   # the command of the last clean period, if any
        self._periods: deque = deque(maxlen=PERIOD_WINDOW)   # recent positive periods [s]
        self._contacts: deque = deque(maxlen=PERIOD_WINDOW)  # stamps of states that ended a contact
        self._given: Optional[float] = None   # the stamp of s' of the transition the last state closed
        self._median: Optional[float] = float('nan')          # theirs; None: not taken since the last

    @property
    def measured_period(self) -> float:
        """Median of the recent state periods [s] (NaN before any)."""
        # Taken once per new period: a node asks for it (period_error) several times per state.
        if self._median is None:
            self._median = float(np.median(self._periods))
        return self._median

    @property
    def period_error(self) -> str:
        """Why the stream is refused ('' while its period agrees with ``dt``)."""
        if len(self._periods) < MIN_PERIODS:
            return ''
        measured = self.measured_period
        if abs(measured - self.dt) <= STREAM_TOLERANCE * self.dt:
            return ''
        return (f'the state stream comes every {measured:.4g} s (median of the last {len(self._periods)} '
                f'periods) but parameter dt is {self.dt:g} s: every transition refused until they agree')

    def reset(self) -> None:
        """Forget the previous state (the held command stays: the actuator still holds it)."""
        self._last = None
        self._a_prev = None

    def on_command(self, a) -> bool:
        """Hold command a from now on; False (counted) if it has the wrong size or is non-finite."""
        a = np.ravel(np.asarray(a, dtype=float))
        if a.size != self.n_actions or not np.all(np.isfinite(a)):
            self.rejected['bad_command'] += 1
            return False
        self._a = a
        return True

    def on_contact(self, stamp: float) -> bool:
        """A wall contact in the period that ends at the state stamped ``stamp`` [s].

        The contact comes before its state (docs/driver_contract.md §2a), but DDS keeps no order
        across topics: True when it ends the newest transition handed out, which the caller then
        takes back (counted as refused, ``wall_contact``); an older one is counted ``late_contact``.
        """
        self._contacts.append(float(stamp))
        if self._given is not None and abs(self._given - stamp) <= CONTACT_MATCH:
            self._given = None
            self.accepted -= 1
            self.rejected['wall_contact'] += 1
            return True
        if self._last is not None and stamp <= self._last[0] + CONTACT_MATCH:
            self.rejected['late_contact'] += 1
        return False

    def on_state(self, t: float, s) -> Optional[Transition]:
        """Take the state at time t; return the transition it closes, or None."""
        self._given = None
        s = np.ravel(np.asarray(s, dtype=float))
        if s.size != self.n_states or not np.all(np.isfinite(s)) or not np.isfinite(t):
            self.rejected['non_finite'] += 1
            self.reset()
            return None
        last, self._last = self._last, (float(t), s)
        if last is None:
            return None
        t0, s0 = last
        period = t - t0
        # The command of the period before this one, and of this one if it is a clean period.
        a_prev, self._a_prev = self._a_prev, None
        if period <= 0:
            self.rejected['time_backwards'] += 1
            self._last = (float(t), s)
            return None
        if abs(period - self.dt) <= self.dt_tolerance * self.dt and self._a is not None:
            self._a_prev = self._a.copy()
        self._periods.append(period)
        self._median = None
        if self.period_error:
            self.rejected['stream_period'] += 1
            return None
        if abs(period - self.dt) > self.dt_tolerance * self.dt:
            self.rejected['period'] += 1
            return None
        if self._a is None:
            self.rejected['no_command'] += 1
            return None
        if any(abs(c - t) <= CONTACT_MATCH for c in self._contacts):
            self.rejected['wall_contact'] += 1
            return None
        x = np.concatenate([s0, self._a])
        if np.any(x < self.x_lo) or np.any(x > self.x_hi) or np.any(s < self.x_lo[:self.n_states]) \
                or np.any(s > self.x_hi[:self.n_states]):
            self.rejected['outside_box'] += 1
            return None
        self.accepted += 1
        self._given = float(t)
        return Transition(t=t0, s=s0, a=self._a.copy(), s_next=s, a_prev=a_prev)


def rows_of(transitions, n: int, m: int, previous_action: bool = False) -> tuple:
    """(S (N, n), A (N, m), S' (N, n)) of transitions; A (N, 2m) = [a_prev, a] with previous_action."""
    A = np.array([tr.a for tr in transitions]).reshape(-1, m)
    if previous_action:
        A = np.hstack([np.array([tr.a_prev for tr in transitions]).reshape(-1, m), A])
    return (np.array([tr.s for tr in transitions]).reshape(-1, n), A,
            np.array([tr.s_next for tr in transitions]).reshape(-1, n))


def transitions_of(t, S, A, S1, m: int, previous_action: bool = False) -> List[Transition]:
    """Transitions of rows in ``rows_of``' layout (A holds [a_prev, a] with previous_action); t (N, 1)."""
    if previous_action:
        return [Transition(float(t[i, 0]), S[i], A[i, m:], S1[i], a_prev=A[i, :m]) for i in range(len(S))]
    return [Transition(float(t[i, 0]), S[i], A[i], S1[i]) for i in range(len(S))]


def refusal(tr: Transition, lo: np.ndarray, hi: np.ndarray, m: int, previous_action: bool = False) -> str:
    """Why the learner refuses ``tr`` ('' if it does not), for the box [lo, hi] over x = [s, a].

    'rejected_transition': a non-finite value, or one more than a box side outside the box (its
    x or s'; with ``previous_action`` its a_prev too); 'no_previous_action': with
    ``previous_action``, none was recorded (the first transition after a gap: none is made up).
    """
    x, n = tr.x, lo.size - m
    span = hi - lo
    lo, hi = lo - span, hi + span
    if not (np.isfinite(tr.t) and np.all(np.isfinite(x)) and np.all(np.isfinite(tr.s_next))
            and np.all((x >= lo) & (x <= hi)) and np.all((tr.s_next >= lo[:n]) & (tr.s_next <= hi[:n]))):
        return 'rejected_transition'
    if not previous_action:
        return ''
    if tr.a_prev is None:
        return 'no_previous_action'
    a_prev = np.ravel(np.asarray(tr.a_prev, dtype=float))
    if not (a_prev.size == m and np.all(np.isfinite(a_prev))
            and np.all((a_prev >= lo[n:]) & (a_prev <= hi[n:]))):
        return 'rejected_transition'
    return ''
