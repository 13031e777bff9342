"""Integral action on the nominal model (control/integral.py): offset-free, bounded, off by default."""
from dataclasses import replace

import numpy as np
import pytest

from blimp_learning.control.config import ControllerConfig
from blimp_learning.control.integral import IntegralParams, IntegralTracker
from blimp_learning.evaluation.loop import ClosedLoop
from blimp_learning.online.config import LearnerConfig
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation


def hold(gain, goal=0.3, seconds=60.0):
    """The nominal model (learning off) holding a goal: (loop, heights of the last 20 s)."""
    sim = Simulation(BlimpHeave.realistic(), [0.0, 0.0], 4, CommandHold([0.0], 1.0))
    controller = replace(ControllerConfig(), integral=IntegralParams(gain=gain))
    lp = ClosedLoop(sim, LearnerConfig(learning=False, seed=4), controller)
    lp.run(5.0)
    lp.set_goal(goal)
    lp.run(seconds)
    return lp, np.array(lp.record.h[-80:])


def test_the_integral_removes_the_nominal_models_steady_state_error():
    _, plain = hold(0.0)
    lp, integral = hold(0.1)
    assert isinstance(lp.tracker, IntegralTracker)
    # the lift the nominal model does not know (measured: 0.031 m regulated at the goal; 0.04-0.07
    # with a* applied within the tolerance, before goals were regulated there)
    assert plain.mean() - 0.3 > 0.02
    assert abs(integral.mean() - 0.3) < 0.02
    true_trim = lp.sim.model.trim_action()
    assert lp.tracker.i == pytest.approx(true_trim, abs=0.05)   # the integral is the missing trim


def test_the_integral_is_bounded_frozen_at_saturation_and_reset_at_speed():
    class Stub:   # a tracker whose command is always at the upper limit
        law = None

        def set_model(self, A, B, f, s_star, a_star, f_ends=None, braking=None):
            return 'law'

        def command(self, s, a_prev=None):
            return np.array([1.0]), False
    tracker = IntegralTracker(Stub(), IntegralParams(gain=1.0, limit=0.2), dt=0.25)
    tracker.set_model(None, None, None, [0.5, 0.0], [0.0])
    for _ in range(10):
        a, _ = tracker.command([0.0, 0.0])           # below the goal: i would grow, a is saturated
    assert tracker.i == 0.0 and a[0] == 1.0
    for _ in range(10):
        tracker.command([1.0, 0.0])                  # above: it may come down, to the limit
    assert tracker.i == -0.2
    tracker.set_model(None, None, None, [0.5, 0.3], [0.0])   # a target at speed
    tracker.command([1.0, 0.0])
    assert tracker.i == 0.0
    assert not isinstance(ControllerConfig().tracker(), IntegralTracker)   # off by default
    with pytest.raises(ValueError, match='parameter integral.limit'):
        replace(ControllerConfig(), integral=IntegralParams(limit=0.0)).validate()
