"""Goal heights without ROS: clipping, cancelling, the trim, learning off, the mode switch."""
import numpy as np
import pytest

from blimp_learning.evaluation.loop import ClosedLoop, true_predict
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.goals import goal_height, trim
from blimp_learning.online.learner import OnlineLearner
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation


def loop(seed=0, **cfg):
    sim = Simulation(BlimpHeave.realistic(), [0.0, 0.0], seed, CommandHold([0.0], 1.0))
    return ClosedLoop(sim, LearnerConfig(seed=seed, n_candidates=300, **cfg))


def test_a_goal_outside_the_box_is_clipped_with_a_warning_and_nan_cancels():
    assert goal_height(0.4, -1.0, 1.0) == (0.4, '')
    h, warning = goal_height(1.7, -1.0, 1.0)
    assert h == 1.0 and 'goal z 1.7 m outside' in warning and 'clipped to 1 m' in warning
    assert goal_height(-np.inf, -1.0, 1.0)[0] == -1.0
    assert goal_height(np.nan, -1.0, 1.0) == (None, '')
    learner = OnlineLearner(LearnerConfig())
    pub, warning = learner.set_goal(-3.0, 1.0)
    assert 'clipped to -1 m' in warning
    np.testing.assert_array_equal(pub.s_star, [-1.0, 0.0])
    assert learner.goal.h == -1.0 and learner.goal.asked == -3.0
    pub, report = learner.cycle(2.5)
    assert report.mode == 'goal' and report.goal_h == -1.0 and pub.s_star[0] == -1.0
    assert learner.set_goal(np.nan, 3.0) == (None, '')
    assert learner.goal is None and learner.counts['goals_cancelled'] == 1
    pub, report = learner.cycle(5.0)
    assert report.mode == 'explore' and learner.target is not None   # exploring again
    np.testing.assert_array_equal(pub.s_star, learner.target[:2])


def test_a_goal_ends_goal_timeout_after_its_newest_message():
    learner = OnlineLearner(LearnerConfig(goal_timeout=10.0))
    learner.set_goal(0.5, 0.0)
    assert learner.cycle(7.5)[1].mode == 'goal'
    learner.set_goal(0.5, 8.0)                       # the same goal again: renewed, not new
    assert learner.counts['goals'] == 1
    assert learner.cycle(15.0)[1].mode == 'goal'
    pub, report = learner.cycle(18.0)
    assert report.mode == 'explore' and 'timed out' in report.reason
    assert learner.counts['goals_timed_out'] == 1 and pub is not None
    learner.set_goal(0.2, 100.0)
    assert learner.cycle(5.0)[1].mode == 'goal'     # the clock went back: timed from now
    assert learner.cycle(14.0)[1].mode == 'goal' and learner.cycle(15.0)[1].mode == 'explore'


def test_the_trim_is_the_root_of_the_models_hdot():
    def predict(S, A):   # ḣ' = ḣ + 0.04 (a − 0.3): held by a = 0.3
        return np.column_stack([S[:, 0], S[:, 1] + 0.04 * (A[:, 0] - 0.3)]), None
    assert trim(predict, 0.2, -1.0, 1.0) == pytest.approx(0.3, abs=1e-9)
    blimp = BlimpHeave.realistic()
    assert trim(true_predict(blimp), 0.5, -1.0, 1.0) == pytest.approx(blimp.trim_action(), abs=2e-3)
    # No action holds it (a lift beyond the thrust): the action nearest to holding it.
    assert trim(true_predict(blimp.replaced(L0=1.0)), 0.0, -1.0, 1.0) == -1.0
    # The nominal double integrator's trim: 0 at every height.
    config = LearnerConfig()
    assert trim(lambda S, A: (config.nominal(S, A), None), 0.7, -1.0, 1.0) == pytest.approx(0.0, abs=1e-12)


def test_after_learning_the_trim_is_the_sims_hover_action():
    lp = loop(seed=0)
    lp.run(120.0)
    lp.set_goal(0.0)
    n, refits = len(lp.learner.posterior), sum(r.refit for r in lp.record.reports)
    lp.run(120.0)                     # learning goes on at the goal, from its own transitions
    assert len(lp.learner.posterior) >= n + 400 and sum(r.refit for r in lp.record.reports) > refits
    true = lp.sim.model.trim_action()   # the lift of now (it drifts)
    assert abs(true) > 0.08           # the nominal model's trim, 0, is off by |true|
    # within 0.05 of the box's action side 2 and under half the nominal's error (measured: 0.02 on
    # the 16-step MPC's exploration, 0.047 on the 40-step one's)
    assert abs(lp.learner.trim - true) < min(0.05, 0.5 * abs(true)), (lp.learner.trim, true)
    h = np.array(lp.record.h[-160:])
    assert abs(h.mean()) < 0.06       # and it holds the goal


def test_learning_off_publishes_the_nominal_model_only():
    lp = loop(seed=1, learning=False)
    lp.run(30.0)
    A0, B0 = lp.learner.config.prior()
    assert not lp.learner.fitted and len(lp.learner.buffer) > 100   # the transitions are kept
    pub, _ = lp.learner.set_goal(0.3, lp.sim.t)
    np.testing.assert_array_equal(pub.A, A0)
    np.testing.assert_array_equal(pub.B, B0)
    np.testing.assert_allclose(pub.f, [0.3, 0.0], atol=1e-12)
    assert lp.learner.trim == pytest.approx(0.0, abs=1e-12)


def test_a_mode_switch_drops_no_command():
    lp = loop(seed=2)
    lp.run(40.0)
    before = lp.supervisor.counts.copy()    # (the first cycle's 2.5 s without a model)
    for z in (0.5, np.nan, -0.4, 0.6, np.nan):
        lp.set_goal(z)
        lp.run(10.0)
    fallbacks = {k: v - before[k] for k, v in lp.supervisor.counts.items() if k.startswith('fallback')}
    assert set(fallbacks.values()) <= {0}, fallbacks   # never the safe command across the switches
    assert len(lp.record.commands) == len(lp.record.h) == 360
    modes = [r.mode for r in lp.record.reports[-20:]]
    assert 'goal' in modes and 'explore' in modes
