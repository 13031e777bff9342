"""Integral action on the height error: the nominal model made offset-free (docs/architecture.md §3).

The baseline a practitioner flies instead of learning: the MPC (or LQR) on the nominal model,
with an integral of the height error added to its command while the target is at rest,

    i_k = clip(i_{k−1} + k_i·dt·(h* − h_k), ±limit),    a_k = sat(a_tracker(s_k) + i_k),

frozen while a_k saturates in the direction i would grow (anti-windup) and reset while the
target is at speed (exploration's run-ups; not a goal moving, which the MPC tracks as a steady
motion, control/mpc.py: the sine's peaks of 0.105 m/s reset it twice a period). It is kept
from one target at rest to the next: the force it stands for does not change with the height
asked (a goal streamed at 4 Hz, the sine of bench/bench_goals.py, is a new s* every period).
At a constant force the nominal model misses (lift, a weaker reverse thrust at the trim),
h − h* → 0: the integral becomes the trim the nominal model does not know.

Why an integral of h and not a disturbance observer (offset-free MPC's usual estimate): an
observer estimates the missing force from one-step innovations of ḣ, and with the realistic
sensor (σ_ḣ = 0.02 m/s) against a nominal effect of 0.04 m/s per unit of action per period one
innovation is ±0.5 action units of noise; an integral of h (σ_h = 0.01 m) averages it over its
time constant. It is also what a practitioner adds to a PID loop, and it needs no change to
the MPC: ``IntegralTracker`` wraps any tracker and passes everything else through.
"""
import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np


@dataclass
class IntegralParams:
    """Parameters ``integral.<field>`` of the controller node."""

    gain: float = 0.0        # k_i: action per metre of height error per second; 0: off
    limit: float = 0.5       # |i| at most (action units)
    min_speed: float = 0.1   # m/s: targets faster than this get no integral (it is reset)

    def validate(self) -> 'IntegralParams':
        """Raise ValueError naming the first bad field; return self."""
        checks = [('integral.gain', 0 <= self.gain < math.inf, 'must be finite and non-negative (0: off)'),
                  ('integral.limit', 0 < self.limit <= 2, 'must be in (0, 2] (action units)'),
                  ('integral.min_speed', 0 <= self.min_speed < math.inf, 'must be finite and non-negative')]
        for name, ok, why in checks:
            if not ok:
                raise ValueError(f'{name}: {why}')
        return self


class IntegralTracker:
    """``tracker`` (MPCTracker or LQRTracker) with integral action on h at targets at rest.

    The same calls as the tracker it wraps (``set_model``, ``command``, ``reached``, ``law``,
    its counts); the integral ``i`` is in ``self.i``.
    """

    def __init__(self, tracker, params: IntegralParams, dt: float, a_min: float = -1.0, a_max: float = 1.0):
        self.inner, self.params = tracker, params.validate()
        self.dt, self.a_min, self.a_max = float(dt), float(a_min), float(a_max)
        self.i = 0.0
        self._s_star: Optional[np.ndarray] = None

    def __getattr__(self, name):
        return getattr(self.inner, name)   # phase, counts, law, solve times, ...

    def set_model(self, A, B, f, s_star, a_star, f_ends=None, braking=None):
        """The wrapped tracker's ``set_model``; its s* is the integral's reference."""
        law = self.inner.set_model(A, B, f, s_star, a_star, f_ends, braking)
        self._s_star = np.ravel(np.asarray(s_star, dtype=float))
        return law

    def command(self, s, a_prev=None) -> Tuple[np.ndarray, bool]:
        """(a + i saturated, reached) with i integrated from this state's height error."""
        a, reached = self.inner.command(s, a_prev)
        s = np.asarray(s, dtype=float)
        steady = getattr(getattr(self.inner, 'law', None), 'drift', None) is not None   # a goal moving
        if (self._s_star is None or (abs(self._s_star[1]) > self.params.min_speed and not steady)
                or not np.all(np.isfinite(s))):
            self.i = 0.0
            return a, reached
        step = self.params.gain * self.dt * float(self._s_star[0] - s[0])
        u = float(a[0]) + self.i
        if not ((u >= self.a_max and step > 0) or (u <= self.a_min and step < 0)):   # anti-windup
            self.i = float(np.clip(self.i + step, -self.params.limit, self.params.limit))
        return np.array([float(np.clip(float(a[0]) + self.i, self.a_min, self.a_max))]), reached
