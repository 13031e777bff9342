"""How a recorded flight went (``evaluation.flight``), from the bag's topics alone (no rclpy).

The heights are the recorded states', the commands the controller's (/blimp/motor_cmd), the
wall contacts the /blimp/contact messages (the sim's own count on /diagnostics where the topic
was not recorded), the targets the learner's last reported counts and the solve times the
controller's last reported MPC figures.
"""
from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from blimp_learning.bag.recorded import Run
from blimp_learning.bag.settings import CONTROLLER_STATUS, SIM_STATUS, learner_counts, learner_status
from blimp_learning.contract import CONTACT
from blimp_learning.evaluation.flight import FlightSummary, summarise_flight


def _number(text: Optional[str]) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float('nan')


def recorded_flight(run: Run, h_lo: float, h_hi: float, reach_times: Sequence[float] = (),
                    counts: Optional[dict] = None) -> FlightSummary:
    """The FlightSummary of a recorded run in the height box [h_lo, h_hi].

    ``reach_times`` [s] come from the learner re-run on the bag (``rerun``: the recorded
    learner's own when it reproduced the recorded targets), which the bag does not carry;
    ``counts`` (its reached and abandoned) stand in where the learner recorded none.
    """
    recorded = learner_counts(run)
    if 'reached' not in recorded and counts is not None:
        recorded = counts
    contacts = run.counts.get(CONTACT)
    if contacts is None:   # the topic was not recorded: the sim's own count, if a sim ran
        contacts = np.nan_to_num(_number(learner_status(run, SIM_STATUS).get('wall_contacts')))
    solves = learner_status(run, CONTROLLER_STATUS)
    flight = summarise_flight(run.states.h, run.commands.a[:, 0], h_lo, h_hi, contacts,
                              recorded.get('reached', 0), recorded.get('abandoned', 0), reach_times)
    return replace(flight, solve_mean=_number(solves.get('solve_ms_mean')),
                   solve_p99=_number(solves.get('solve_ms_p99')))
