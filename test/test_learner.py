"""The learner's cycle without ROS: Algorithm 1 in the numpy closed loop, persistence, limits."""
import numpy as np
import pytest

from blimp_learning.learner import LearnerConfig, OnlineLearner
from blimp_learning.loop import ClosedLoop, held_out_set, rmse
from blimp_learning.transitions import Transition
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

Q, R, TOL = np.diag([10.0, 1.0]), np.eye(1), [0.05, 0.05]


def loop(seed=0, **cfg):
    model = BlimpHeave.realistic()
    sim = Simulation(model, [0.0, 0.0], seed, CommandHold([0.0], 1.0))
    config = LearnerConfig(seed=seed, noise_floor=0.01, n_candidates=500, **cfg)
    return ClosedLoop(sim, config, Q, R, TOL, test=held_out_set(model, 200, seed=5))


def test_closed_loop_grows_the_active_set_and_is_reproducible():
    a, b = loop(seed=1), loop(seed=1)
    ra, rb = a.run(80.0), b.run(80.0)
    xa = np.array([tr.x for tr in a.learner.active])
    assert len(xa) >= 5
    assert a.learner.counts['reached'] >= 1
    np.testing.assert_array_equal(xa, np.array([tr.x for tr in b.learner.active]))
    np.testing.assert_array_equal(ra.commands, rb.commands)
    assert np.all(np.abs(ra.commands) <= 1.0)
    # every active point is a real transition: its x lies in the box
    assert np.all(xa >= a.learner.lo) and np.all(xa <= a.learner.hi)
    assert ra.active == sorted(ra.active)


def test_save_and_restore_give_the_same_model(tmp_path):
    a = loop(seed=2)
    a.run(60.0)
    path = tmp_path / 'learner.npz'
    a.learner.save(path)
    b = OnlineLearner(a.learner.config)
    b.restore(path)
    assert len(b.active) == len(a.learner.active) and b.model_seq == a.learner.model_seq
    X, S1 = held_out_set(BlimpHeave.realistic(), 50, seed=3)
    np.testing.assert_allclose(rmse(b.model, X, S1), rmse(a.learner.model, X, S1), rtol=1e-9)


def test_restore_rejects_foreign_files(tmp_path):
    bad = tmp_path / 'x.npz'
    bad.write_bytes(b'not a zip')
    with pytest.raises(ValueError, match='not a readable learner state'):
        OnlineLearner(LearnerConfig()).restore(bad)
    np.savez(tmp_path / 'y.npz', format=np.array('something else'))
    with pytest.raises(ValueError, match='not a learner state file'):
        OnlineLearner(LearnerConfig()).restore(tmp_path / 'y.npz')


def test_gain_threshold_stops_asking_for_targets():
    lp = loop(seed=0, gain_threshold=1e6)
    lp.run(80.0)
    assert lp.learner.converged
    assert lp.learner.target is None
    assert any(r.reason == 'best information gain below threshold' for r in lp.record.reports)


@pytest.mark.parametrize('rule', ['default', 'paper'])   # paper queues one target per output
def test_max_active_caps_the_active_set(rule):
    lp = loop(seed=0, max_active=5, rule=rule)
    lp.run(120.0)
    assert len(lp.learner.active) == 5 and lp.learner.converged


def test_timed_out_target_takes_the_closest_transition():
    learner = OnlineLearner(LearnerConfig(target_timeout=5.0))
    learner.cycle(0.0)                       # first (random) target
    target = learner.target.copy()
    near = Transition(0.0, target[:2] + 0.5, target[2:], target[:2])
    far = Transition(0.25, target[:2] + 0.9, target[2:], target[:2])
    learner.observe(far)
    learner.observe(near)
    learner.cycle(2.5)
    assert learner.active == []              # not reached and not timed out yet
    learner.cycle(5.0)
    assert learner.active == [near] and learner.counts['abandoned'] == 1


@pytest.mark.parametrize('field,value,match', [
    ('rule', 'best', 'parameter rule'), ('x_hi', (-2.0, 0.6, 1.0), 'parameter x_hi'),
    ('dt', -0.1, 'parameter dt'), ('target', 'other', 'parameter target'),
    ('prior_B', (1.0,), 'parameter prior_B'), ('length_floor', -0.5, 'parameter length_floor'),
])
def test_config_errors_name_the_parameter(field, value, match):
    with pytest.raises(ValueError, match=match):
        LearnerConfig(**{field: value}).validate()


def test_length_floor_is_a_fraction_of_each_box_side():
    learner = OnlineLearner(LearnerConfig(length_floor=0.5, noise_floor=0.01, n_candidates=100))
    rng = np.random.default_rng(3)
    X = learner.lo + rng.random((12, 3)) * (learner.hi - learner.lo)
    S1 = X[:, :2] + 0.01 * rng.normal(size=(12, 2))
    gp = learner._new_model().fit(X[:, :2], X[:, 2:], S1).gp
    np.testing.assert_allclose(gp.length_floor_, 0.5 * (learner.hi - learner.lo))
    assert np.all(gp.params['M'] >= gp.length_floor_ * (1 - 1e-9))


def test_jacobians_of_the_wrong_sign_fall_back_to_the_nominal_model():
    from blimp_learning.learner import plausible
    A0, B0 = LearnerConfig().prior()
    assert plausible(A0, B0, B0)
    assert not plausible(A0, -B0, B0)                      # thrust pushing down: LQR would diverge
    assert not plausible(3.0 * A0, B0, B0)                 # explosive per-step growth
    assert not plausible(A0, np.full_like(B0, np.nan), B0)
    # a fitted learner whose model returns a flipped B publishes the nominal (A0, B0), counted
    a = loop(seed=1)
    a.run(80.0)
    learner = a.learner
    assert learner.fitted
    real = learner.model.linearize
    learner.model.linearize = lambda s, x: (lambda A, B, f: (A, -np.abs(B) - 1.0, f))(*real(s, x))
    before = learner.counts['jacobian_fallback']
    pub = learner._publication(learner.target)
    np.testing.assert_array_equal(pub.B, B0)
    np.testing.assert_array_equal(pub.A, A0)
    assert learner.counts['jacobian_fallback'] == before + 1


def test_restarts_only_when_the_active_set_doubled_warm_refits_between():
    a = loop(seed=1)
    calls = []
    make = a.learner._new_model

    def recording_model():
        model = make()
        fit = model.fit

        def recorded(S, A, S1, **kw):
            calls.append((len(S), kw.get('warm_only', False)))
            return fit(S, A, S1, **kw)
        model.fit = recorded
        return model
    a.learner._new_model = recording_model
    a.run(250.0)
    sizes = [n for n, _ in calls]
    assert len(sizes) >= 4 and sizes == sorted(sizes)
    expected_full, last = [], 0
    for n in sizes:
        if n >= 2 * last:
            expected_full.append(n)
            last = n
    assert [n for n, warm in calls if not warm] == expected_full
    assert any(warm for _, warm in calls)


def test_a_capped_learner_holds_the_blimp_at_the_centre_of_the_box():
    lp = loop(seed=0, max_active=5)
    lp.run(120.0)
    assert lp.learner.converged
    pub, _ = lp.learner.cycle(lp.sim.t)
    np.testing.assert_array_equal(pub.s_star, [0.0, 0.0])
    # the trim action: the model predicts the centre stays put under it
    mean, _ = lp.learner.model.predict(pub.s_star, pub.a_star)
    assert np.all(np.abs(mean - pub.s_star) < [0.01, 0.01])
    heights = []
    for _ in range(240):                      # 60 s more, the controller tracking the hold
        lp.step()
        heights.append(lp.sim.state[0])
    assert lp.learner.cycle(lp.sim.t)[0].model_seq == pub.model_seq   # the same hold, republished
    # Five points give a rough trim: over seeds 0-5, length_floor 0.3 and both nominal models tried
    # (prior_B's h entry 0 and 0.0049) the last 20 s stayed 0.06-0.42 m from the centre; this
    # case 0.31 m. Without the hold the blimp left the box (|h| > 1 m).
    assert np.max(np.abs(heights[-80:])) < 0.5
