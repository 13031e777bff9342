"""How a flight went, beside how much it taught: the room, the targets, the motor, the controller.

One summary for every place a flight is summarised (the numpy loop, `blimp demo`,
`blimp experiment online`, `blimp eval`): the share of states outside the height box by more than
OUTSIDE_MARGIN and the largest |h|, wall contacts, targets reached and abandoned with the median
time to reach, the share of saturated commands, and the controller's solve time.
"""
from dataclasses import dataclass
from typing import List, Sequence

import numpy as np

OUTSIDE_MARGIN = 0.05   # m beyond the box before a state counts as outside (the sensor's noise is 1 cm)
SATURATED = 0.999       # |a| at or above this is a saturated command


@dataclass
class FlightSummary:
    """The figures of one flight (NaN where a figure has no data)."""

    outside: float          # share of states with h outside [h_lo − margin, h_hi + margin]
    max_abs_h: float        # m
    contacts: int           # wall contacts
    reached: int
    abandoned: int
    median_reach: float     # s from a target's publication to the transition that reached it
    saturated: float        # share of commands at |a| ≥ SATURATED
    solve_mean: float       # ms per controller solve
    solve_p99: float        # ms

    @property
    def reached_share(self) -> float:
        """Reached over reached + abandoned (NaN with no target ended)."""
        done = self.reached + self.abandoned
        return self.reached / done if done else float('nan')

    def line(self) -> str:
        """One line for logs and summaries."""
        return (f'outside the box {100 * self.outside:.1f} % (max |h| {self.max_abs_h:.2f} m), '
                f'wall contacts {self.contacts}; targets reached {self.reached}, abandoned {self.abandoned} '
                f'({100 * self.reached_share:.0f} %, median {self.median_reach:.1f} s to reach); '
                f'saturated commands {100 * self.saturated:.0f} %; controller solve {self.solve_mean:.2f} ms '
                f'mean, {self.solve_p99:.2f} ms p99')


def _nan_stat(values, fn) -> float:
    values = np.asarray(values, dtype=float)
    return float(fn(values)) if values.size else float('nan')


def summarise_flight(h: Sequence[float], commands: Sequence[float], h_lo: float, h_hi: float,
                     contacts: int = 0, reached: int = 0, abandoned: int = 0,
                     reach_times: Sequence[float] = (), solve_seconds: Sequence[float] = ()) -> FlightSummary:
    """The FlightSummary of heights ``h`` (n,), ``commands`` (k,) and the counts of the flight."""
    h = np.asarray(h, dtype=float)
    h = h[np.isfinite(h)]
    a = np.abs(np.asarray(commands, dtype=float))
    solve_ms = 1e3 * np.asarray(solve_seconds, dtype=float)
    return FlightSummary(
        outside=_nan_stat((h < h_lo - OUTSIDE_MARGIN) | (h > h_hi + OUTSIDE_MARGIN), np.mean),
        max_abs_h=_nan_stat(np.abs(h), np.max), contacts=int(contacts), reached=int(reached),
        abandoned=int(abandoned), median_reach=_nan_stat(reach_times, np.median),
        saturated=_nan_stat(a >= SATURATED, np.mean), solve_mean=_nan_stat(solve_ms, np.mean),
        solve_p99=_nan_stat(solve_ms, lambda x: np.percentile(x, 99)))


class FlightLog:
    """A simulated flight's observed heights and applied commands, one of each per sim step.

    For loops that step a ``blimp_sim.simulation.Simulation`` out of sight (the lockstep node
    graph of ``blimp demo`` and ``blimp experiment online``): ``record`` after each callback.
    """

    def __init__(self, simulation):
        self.simulation, self.t = simulation, simulation.t
        self.h: List[float] = []
        self.commands: List[float] = []

    def record(self) -> bool:
        """Log the sim's observed h and the command it applied, if it stepped since; whether it did."""
        sim = self.simulation
        if sim.t == self.t:
            return False
        self.t = sim.t
        self.h.append(float(sim.observed[0]))
        self.commands.append(float(sim.last_action[0]))
        return True

    def summary(self, learner, controller, tracker) -> FlightSummary:
        """The FlightSummary of the flight so far (``loop_flight``)."""
        return loop_flight(self.h, self.commands, self.simulation.contacts, learner, controller, tracker)


def loop_flight(h: Sequence[float], commands: Sequence[float], contacts: int, learner, controller,
                tracker) -> FlightSummary:
    """The FlightSummary of a simulated flight (``summarise_flight``), the numpy loop's or the nodes'.

    The box of the ``controller``'s settings (ControllerConfig), the sim's wall ``contacts``, the
    ``learner``'s (OnlineLearner) targets and the ``tracker``'s solve times (none for the LQR).
    """
    c = learner.counts
    return summarise_flight(h, commands, controller.x_lo[0], controller.x_hi[0], contacts, c['reached'],
                            c['abandoned'], learner.reach_times, getattr(tracker, 'solve_times', ()))
