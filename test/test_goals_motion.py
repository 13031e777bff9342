"""A goal moving (streamed: a profile, a joystick): its rate, the trim at its speed, the MPC's reference."""
import numpy as np
import pytest

from blimp_learning.control.mpc import STEADY_TOL, MPCTracker
from blimp_learning.evaluation.loop import ClosedLoop, true_predict
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.goals import GOAL_MAX_RATE, GOAL_RATE_GAP, Goal, goal_rate, trim
from blimp_learning.online.learner import OnlineLearner
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation


def test_a_streamed_goal_moves_at_its_rate_and_a_jump_or_a_pause_stands_still():
    previous = Goal(0.2, 0.2, 10.0)
    assert goal_rate(None, 0.3, 10.25) == 0.0
    assert goal_rate(previous, 0.225, 10.25) == pytest.approx(0.1)
    assert goal_rate(previous, 0.2 + 0.25 * GOAL_MAX_RATE * 1.5, 10.25) == 0.0    # a step, not a motion
    assert goal_rate(previous, 0.25, 10.0 + GOAL_RATE_GAP + 0.5) == 0.0            # two goals, not one
    moving = Goal(0.2, 0.2, 10.0, rate=0.1)
    assert moving.at(10.5) == pytest.approx((0.25, 0.1))
    assert moving.at(10.0 + GOAL_RATE_GAP + 0.5) == (0.2, 0.0)   # no newer message: it stands still
    assert Goal(0.2, 0.2, 10.0).at(10.5) == (0.2, 0.0)


def test_the_trim_at_a_speed_holds_that_speed_by_the_model():
    blimp = BlimpHeave.realistic()
    predict = true_predict(blimp)
    for h, hdot in ((0.0, 0.0), (0.5, 0.1), (-0.4, -0.08)):
        a = trim(predict, h, -1.0, 1.0, hdot)
        # within the MPC's test of a steady motion (the grid's interpolation alone: 3e-5 m/s)
        assert abs(predict(np.array([[h, hdot]]), np.array([[a]]))[0][0, 1] - hdot) < STEADY_TOL
    assert trim(predict, 0.5, -1.0, 1.0, 0.1) > trim(predict, 0.5, -1.0, 1.0)   # drag: more thrust


def test_a_streamed_goal_publishes_its_motion_and_the_action_holding_it():
    learner = OnlineLearner(LearnerConfig(prior_A=(1.0, 0.25, 0.0, 0.97)))   # a nominal model with drag
    pub, _ = learner.set_goal(0.2, 10.0)
    np.testing.assert_array_equal(pub.s_star, [0.2, 0.0])
    pub, _ = learner.set_goal(0.225, 10.25)
    np.testing.assert_allclose(pub.s_star, [0.225, 0.1])
    assert abs(pub.f[1] - 0.1) < STEADY_TOL and learner.trim > 0   # thrust against the drag at 0.1 m/s
    pub, report = learner.cycle(10.5)                               # the cycle between two messages
    np.testing.assert_allclose(pub.s_star, [0.25, 0.1])
    pub, _ = learner.cycle(10.25 + GOAL_RATE_GAP + 1.0)             # the stream stopped: the goal stands
    np.testing.assert_allclose(pub.s_star, [0.225, 0.0])


def tracker():
    """The MPC on a linear blimp with drag: ḣ' = 0.97 ḣ + 0.04 a."""
    mpc = MPCTracker(dt=0.25)
    A, B = np.array([[1.0, 0.25], [0.0, 0.97]]), np.array([[0.005], [0.04]])
    return mpc, A, B


def test_a_steady_motion_is_tracked_as_a_reference_moving_at_its_speed():
    mpc, A, B = tracker()
    r = 0.08
    a_star = 0.03 * r / 0.04                     # holds ḣ = r: 0.97 r + 0.04 a = r
    s_star = np.array([0.0, r])
    law = mpc.set_model(A, B, A @ s_star + B[:, 0] * a_star, s_star, [a_star])
    np.testing.assert_allclose(law.drift, [r * 0.25, 0.0])
    assert not law.at_speed and law.a_ref == pytest.approx(a_star)
    # Flying on the moving reference, 0.08 m/s through s* and on past it, the command stays a*: the
    # reference moves with the commands since the model was set. (A fixed s* pulled it back:
    # at 0.4 m past s* the command was at the action's lower limit.)
    commands = [mpc.command(s_star + [k * r * 0.25, 0.0], a_star)[0][0] for k in range(20)]
    np.testing.assert_allclose(commands, a_star, atol=0.02)
    # Behind it, the plan catches up: more thrust than a*.
    mpc.set_model(A, B, A @ s_star + B[:, 0] * a_star, s_star, [a_star])
    assert mpc.command(s_star - [0.2, 0.0], a_star)[0][0] > a_star + 0.1


def test_a_target_at_rest_the_model_does_not_hold_keeps_its_fixed_reference():
    mpc, A, B = tracker()
    s_star = np.array([0.3, 0.05])
    law = mpc.set_model(A, B, A @ s_star + B[:, 0] * 0.2, s_star, [0.2])   # ḣ' ≠ ḣ*: no steady motion
    assert law.drift is None
    ahead = mpc.command(s_star + [0.3, 0.0], 0.2)[0][0]
    assert ahead < 0.0                              # pulled back to the fixed s*


def test_a_sine_streamed_as_goals_is_flown_without_the_lag_of_a_point_at_rest():
    sim = Simulation(BlimpHeave.realistic(), [0.0, 0.0], 3, CommandHold([0.0], 1.0))
    lp = ClosedLoop(sim, LearnerConfig(learning=False, seed=3, n_candidates=300))
    lp.set_goal(0.0)
    lp.run(10.0)
    t0, ref, h = lp.sim.t, [], []
    for _ in range(240):   # one period of 0.5 sin(2πt/30) at 4 Hz, the nominal model
        ref.append(0.5 * np.sin(2 * np.pi * (lp.sim.t - t0) / 30.0))
        lp.set_goal(ref[-1])
        lp.step()
        h.append(lp.record.h[-1])
    t = np.arange(240) * 0.25
    X = np.column_stack([np.sin(2 * np.pi * t / 30), np.cos(2 * np.pi * t / 30), np.ones_like(t)])
    c = np.linalg.lstsq(X, np.array(h), rcond=None)[0]
    lag = -np.arctan2(c[1], c[0]) * 30 / (2 * np.pi)
    # measured: a lag of 2.3-2.6 s and an RMS of 0.19-0.20 m regulating to each goal at rest (the
    # perfect model's flight as the nominal's); 0.4-0.6 s and 0.09 m tracking the goal's motion
    assert abs(lag) < 1.0, lag
    assert np.sqrt(np.mean((np.array(h) - ref) ** 2)) < 0.13
