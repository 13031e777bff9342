"""How a goal height was flown: rise time, overshoot, settling, steady-state and RMS error (§7).

A goal holds from its time t0 to the next goal's (or the flight's end) t1; its figures are taken
from the observed heights h at times t in [t0, t1), against the goal h_g, from the height h0 at
t0 (the step is h_g − h0):

* rise time: from t0 until h first passes h0 + 0.9 (h_g − h0) (0 for a step within ``band``;
  NaN if it never does);
* overshoot: how far h went past h_g in the step's direction [m], ≥ 0;
* settling time: from t0 until h stays within ``band`` of h_g to t1 (NaN if it ends outside);
* steady-state error: the mean of h − h_g over the span's last ``tail`` seconds (the second half
  of a shorter span), signed;
* RMS error: of h − h_g over the whole span.

``blimp demo --goals`` prints one line per goal; ``bench/bench_goals.py`` tabulates them.
"""
import math
from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

BAND = 0.05    # m: within the controller's default tolerance of the goal counts as settled
TAIL = 10.0    # s at the end of a goal's span that its steady-state error is the mean over
RISE = 0.9     # share of the step the rise time is counted to


@dataclass
class GoalMetrics:
    """One goal's figures (seconds, metres)."""

    t0: float
    t1: float
    h_goal: float
    h_start: float
    rise_time: float
    overshoot: float
    settling_time: float
    steady_error: float
    rms: float

    def line(self) -> str:
        """'goal 0.50 m at 300 s (from -0.12 m): rise 3.2 s, overshoot 0.05 m, ...'."""
        def s(v, unit, fmt='.2f'):
            return f'{v:{fmt}} {unit}' if math.isfinite(v) else 'never'
        return (f'goal {self.h_goal:.2f} m at {self.t0:.0f} s (from {self.h_start:.2f} m, '
                f'{self.t1 - self.t0:.0f} s): rise {s(self.rise_time, "s", ".1f")}, overshoot '
                f'{self.overshoot:.3f} m, settling {s(self.settling_time, "s", ".1f")}, steady-state '
                f'error {self.steady_error:+.3f} m, RMS {self.rms:.3f} m')


def goal_spans(schedule: Sequence[Tuple[float, float]], t_end: float) -> List[Tuple[float, float, float]]:
    """(t0, t1, h_g) per goal of a schedule [(t, h_g), ...] sorted by time, the last to ``t_end``.

    A NaN h_g (a cancel) ends the span before it and starts none.
    """
    items = sorted(schedule)
    spans = []
    for i, (t0, h) in enumerate(items):
        t1 = items[i + 1][0] if i + 1 < len(items) else t_end
        if not math.isnan(h) and t1 > t0:
            spans.append((float(t0), float(t1), float(h)))
    return spans


def goal_metrics(t: Sequence[float], h: Sequence[float], t0: float, t1: float, h_goal: float,
                 band: float = BAND, tail: float = TAIL) -> GoalMetrics:
    """The figures of one goal from heights h (n,) at times t (n,); ValueError if none in its span."""
    t, h = np.asarray(t, dtype=float), np.asarray(h, dtype=float)
    if t.shape != h.shape or t.ndim != 1:
        raise ValueError(f't and h must be 1-D of one length, got {t.shape} and {h.shape}')
    inside = (t >= t0) & (t < t1)
    if not inside.any():
        raise ValueError(f'no height observed in the goal\'s span [{t0:g}, {t1:g}) s')
    ts, hs = t[inside], h[inside]
    err = hs - h_goal
    h0, step = float(hs[0]), float(h_goal - hs[0])
    direction = 1.0 if step >= 0 else -1.0
    if abs(step) <= band:
        rise = 0.0
    else:
        passed = np.flatnonzero(direction * (hs - h0) >= RISE * abs(step))
        rise = float(ts[passed[0]] - t0) if passed.size else math.nan
    overshoot = max(0.0, float(np.max(direction * err)))
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == len(err) - 1:
        settling = math.nan
    else:
        settling = float(ts[outside[-1] + 1] - t0)
    last = ts >= max(t1 - tail, t0 + (t1 - t0) / 2)
    return GoalMetrics(float(t0), float(t1), float(h_goal), h0, rise, overshoot, settling,
                       float(np.mean(err[last])), float(np.sqrt(np.mean(err ** 2))))


def schedule_metrics(t: Sequence[float], h: Sequence[float], schedule: Sequence[Tuple[float, float]],
                     t_end: float, band: float = BAND, tail: float = TAIL) -> List[GoalMetrics]:
    """``goal_metrics`` of every span of ``schedule`` (``goal_spans``) with heights observed in it."""
    t = np.asarray(t, dtype=float)
    return [goal_metrics(t, h, t0, t1, hg, band, tail) for t0, t1, hg in goal_spans(schedule, t_end)
            if np.any((t >= t0) & (t < t1))]


def parse_goals(text: str) -> List[Tuple[float, float]]:
    """'T:H,T:H,...' → [(T [s], H [m]), ...] by T; H may be nan (a cancel); ValueError names an item."""
    goals = []
    for item in filter(None, (part.strip() for part in text.split(','))):
        try:
            t, h = (float(v) for v in item.split(':'))
        except ValueError:
            raise ValueError(f'goal {item!r}: expected T:H (seconds:metres), e.g. 300:0.5') from None
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f'goal {item!r}: T must be a finite time ≥ 0 s')
        goals.append((t, h))
    if not goals:
        raise ValueError('no goals: expected T:H,... e.g. 300:0.5,360:-0.5')
    return sorted(goals)
