"""Validation rules the nodes' settings share: one rule per kind of value, not one per node."""
import math

import numpy as np

#: The longest period a timer may have [s]. rclpy converts a period to int64 nanoseconds: .inf
#: raised OverflowError at ``create_timer``, 1e12 s a TypeError from the Timer constructor.
MAX_PERIOD = 86400.0
#: The shortest [s]: a timer's resolution; a shorter period truncates to 0 ns, a busy loop.
MIN_PERIOD = 1e-9
#: The largest side of a sampling box. Candidates drawn from it are squared (box-scaled
#: distances, the GP's standardisation); with x_hi 1e308 those overflowed and the targets and
#: the model went non-finite.
MAX_SIDE = 1e150


def is_timer_period(value: float, off: bool = False) -> bool:
    """Whether ``value`` [s] can be the period of a timer: finite, > 0 (≥ 1 ns), at most a day.

    ``off``: 0 (the timer off) too.
    """
    return (off and value == 0) or (math.isfinite(value) and MIN_PERIOD <= value <= MAX_PERIOD)


def timer_period(name: str, value: float, off: bool = False) -> tuple:
    """The (name, check, why) entry of a validation table for a parameter that becomes a timer's period.

    ``off``: 0 turns the timer off.
    """
    why = (f'the period of a timer: must be finite, positive (at least {MIN_PERIOD:g} s) and at most a '
           f'day ({MAX_PERIOD:g} s){"; 0: off" if off else ""}, got {value!r}')
    return name, lambda: is_timer_period(value, off), why


def box_checks(lo, hi, what: str) -> list:
    """(name, check, why) entries for a box [x_lo, x_hi] of one size: finite, hi > lo, sides ≤ MAX_SIDE.

    ``what`` says what the box is for (in the message).
    """
    lo, hi = np.ravel(np.asarray(lo, float)), np.ravel(np.asarray(hi, float))

    def side():   # only once the bounds are finite and of one size
        with np.errstate(over='ignore'):
            return hi - lo

    return [
        ('x_lo', lambda: bool(np.all(np.isfinite(lo))), f'must be finite ({what})'),
        ('x_hi', lambda: bool(np.all(np.isfinite(hi))), f'must be finite ({what})'),
        ('x_hi', lambda: bool(np.all(hi > lo)), 'must exceed x_lo in every entry'),
        ('x_hi', lambda: bool(np.all(side() <= MAX_SIDE)),
         f'x_hi - x_lo must be at most {MAX_SIDE:g} in every entry: too large to sample finitely ({what})'),
    ]


def run_checks(checks) -> None:
    """Raise ValueError ``parameter <name>: <why>`` for the first entry whose check fails."""
    for name, ok, why in checks:
        if not ok():
            raise ValueError(f'parameter {name}: {why}')
