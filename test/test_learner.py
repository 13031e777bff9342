"""The learner's cycle without ROS: Algorithm 1 in the numpy closed loop, persistence, limits."""
import numpy as np
import pytest

from blimp_learning.control.config import ControllerConfig
from blimp_learning.evaluation.loop import ClosedLoop, held_out_set, rmse
from blimp_learning.online.config import LearnerConfig, renamed_settings
from blimp_learning.online.learner import OnlineLearner
from blimp_learning.online.transitions import Transition
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

#: The tracker of the flights whose subject is the learner, not the controller: the LQR's law costs a
#: fraction of the MPC's solves (38 % of a 120 s numpy-loop flight's CPU).
LQR = ControllerConfig(controller='lqr')


def loop(seed=0, controller=None, **cfg):
    model = BlimpHeave.realistic()
    sim = Simulation(model, [0.0, 0.0], seed, CommandHold([0.0], 1.0))
    config = LearnerConfig(seed=seed, noise_floor=0.01, n_candidates=500, **cfg)
    return ClosedLoop(sim, config, controller, test=held_out_set(model, 200, seed=5))


def test_closed_loop_grows_the_active_set_and_is_reproducible():
    # the rule of config/learner.yaml
    a, b = loop(controller=LQR, seed=1, rule='paper'), loop(controller=LQR, seed=1, rule='paper')
    ra, rb = a.run(50.0), b.run(50.0)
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
    a = loop(controller=LQR, seed=2)
    a.run(60.0)
    path = tmp_path / 'learner.npz'
    a.learner.save(path)
    b = OnlineLearner(a.learner.config)
    b.restore(path)
    assert len(b.active) == len(a.learner.active) and b.model_seq == a.learner.model_seq
    X, S1 = held_out_set(BlimpHeave.realistic(), 50, seed=3)
    np.testing.assert_allclose(rmse(b.model, X, S1), rmse(a.learner.model, X, S1), rtol=1e-9)
    np.testing.assert_array_equal(b.model.gp_weight, a.learner.model.gp_weight)
    np.testing.assert_array_equal(b.model.gp_mix, a.learner.model.gp_mix)
    for key, value in a.learner.change.state().items():     # the change detector resumes as it was
        np.testing.assert_array_equal(b.change.state()[key], value)
    # A file written before model_output was named target (value 'prior') restores the same.
    with np.load(path) as f:
        data = {k: f[k] for k in f.files}
    assert str(data.pop('model_output')) == 'residual'
    old = tmp_path / 'old.npz'
    np.savez(old, target=np.array('prior'), **data)
    c = OnlineLearner(a.learner.config)
    c.restore(old)
    np.testing.assert_allclose(rmse(c.model, X, S1), rmse(a.learner.model, X, S1), rtol=1e-9)
    with pytest.raises(ValueError, match='saved with model_output residual, configured delta'):
        OnlineLearner(LearnerConfig(model_output='delta')).restore(old)


def test_settings_recorded_before_the_rename_are_brought_up_to_date():
    assert renamed_settings({'target': 'prior', 'seed': 3}) == {'model_output': 'residual', 'seed': 3}
    assert renamed_settings({'target': 'delta'}) == {'model_output': 'delta'}
    assert renamed_settings({'model_output': 'next'}) == {'model_output': 'next'}
    with pytest.raises(ValueError, match='parameter target: renamed model_output, and both are given'):
        renamed_settings({'target': 'prior', 'model_output': 'residual'})


def test_restore_rejects_foreign_files(tmp_path):
    bad = tmp_path / 'x.npz'
    bad.write_bytes(b'not a zip')
    with pytest.raises(ValueError, match='not a readable learner state'):
        OnlineLearner(LearnerConfig()).restore(bad)
    np.savez(tmp_path / 'y.npz', format=np.array('something else'))
    with pytest.raises(ValueError, match='not a learner state file'):
        OnlineLearner(LearnerConfig()).restore(tmp_path / 'y.npz')


def test_gain_threshold_stops_asking_for_targets():
    lp = loop(controller=LQR, seed=0, gain_threshold=1e6)
    lp.run(30.0)
    assert lp.learner.converged
    assert lp.learner.target is None
    assert any(r.reason == 'best information gain below threshold' for r in lp.record.reports)


@pytest.mark.parametrize('rule', ['default', 'paper'])   # paper queues one target per output
def test_at_max_active_the_learner_keeps_asking_for_targets(rule):
    lp = loop(controller=LQR, seed=0, max_active=5, rule=rule)
    lp.run(40.0)
    seq, targets = lp.learner.model_seq, lp.learner.counts['reached'] + lp.learner.counts['abandoned']
    lp.run(40.0)
    assert len(lp.learner.active) == 5 and not lp.learner.converged
    assert lp.learner.counts['replaced'] > 0
    assert lp.learner.counts['reached'] + lp.learner.counts['abandoned'] > targets   # new targets flown
    assert lp.learner.model_seq > seq and lp.learner.target is not None
    assert lp.record.reports[-1].n_posterior > 100     # every transition, not the 5 points


def test_timed_out_target_takes_the_closest_transition():
    learner = OnlineLearner(LearnerConfig(target_timeout=5.0, coverage_per_cycle=0))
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
    ('dt', -0.1, 'parameter dt'), ('model_output', 'prior', 'parameter model_output'),
    ('prior_B', (1.0,), 'parameter prior_B'), ('length_floor', -0.5, 'parameter length_floor'),
    ('amplitude_floor', 1.0, 'parameter amplitude_floor'),
    ('action_length_ceiling', -1.0, 'parameter action_length_ceiling'),
])
def test_config_errors_name_the_parameter(field, value, match):
    with pytest.raises(ValueError, match=match):
        LearnerConfig(**{field: value}).validate()


def test_length_floor_is_a_fraction_of_each_box_side():
    learner = OnlineLearner(LearnerConfig(length_floor=0.5, noise_floor=0.01, n_candidates=100))
    rng = np.random.default_rng(3)
    X = learner.lo + rng.random((12, 3)) * (learner.hi - learner.lo)
    S1 = X[:, :2] + 0.01 * rng.normal(size=(12, 2))
    gp = learner.new_model().fit(X[:, :2], X[:, 2:], S1).gp
    np.testing.assert_allclose(gp.length_floor_, 0.5 * (learner.hi - learner.lo))
    assert np.all(gp.params['M'] >= gp.length_floor_ * (1 - 1e-9))


def test_action_length_ceiling_is_a_multiple_of_the_action_range():
    learner = OnlineLearner(LearnerConfig(action_length_ceiling=0.8, noise_floor=0.01, n_candidates=100))
    gp = learner.new_model().gp
    side = learner.hi - learner.lo
    np.testing.assert_array_equal(gp.length_ceiling, [np.inf, np.inf, 0.8 * side[2]])
    assert OnlineLearner(LearnerConfig(action_length_ceiling=0.0)).new_model().gp.length_ceiling is None


def test_jacobians_of_the_wrong_sign_fall_back_to_the_nominal_model():
    from blimp_learning.online.linearise import plausible
    A0, B0 = LearnerConfig().prior()
    assert plausible(A0, B0, B0)
    assert not plausible(A0, -B0, B0)                      # thrust pushing down: LQR would diverge
    assert not plausible(3.0 * A0, B0, B0)                 # explosive per-step growth
    assert not plausible(A0, np.full_like(B0, np.nan), B0)
    # a fitted learner whose model returns a flipped B publishes the nominal (A0, B0), counted
    a = loop(controller=LQR, seed=1)
    a.run(20.0)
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
    a = loop(controller=LQR, seed=1, change_threshold=0.0)   # a detected change would prune the active set
    calls = []
    make = a.learner.new_model

    def recording_model():
        model = make()
        fit = model.fit

        def recorded(S, A, S1, **kw):
            calls.append((len(S), kw.get('warm_only', False)))
            return fit(S, A, S1, **kw)
        model.fit = recorded
        return model
    a.learner.new_model = recording_model
    a.run(90.0)   # at least four full fits (doublings), warm ones between
    sizes = [n for n, _ in calls]
    assert len(sizes) >= 4 and sizes == sorted(sizes)
    expected_full, last = [], 0
    for n in sizes:
        if n >= 2 * last:
            expected_full.append(n)
            last = n
    assert [n for n, warm in calls if not warm] == expected_full and len(expected_full) >= 4
    assert any(warm for _, warm in calls)


def test_a_converged_learner_holds_the_blimp_at_the_centre_of_the_box():
    lp = loop(seed=0, max_active=5, gain_threshold=1e6)
    lp.run(40.0)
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
    # case 0.08 m (converged after 40 s of flight; 0.08 after 120 s). Without the hold the blimp
    # left the box (|h| > 1 m).
    assert np.max(np.abs(heights[-80:])) < 0.5


def test_every_accepted_transition_informs_the_posterior_within_the_window():
    lp = loop(controller=LQR, seed=3, rule='paper', window=200, exact_max=50)
    lp.run(70.0)   # 280 transitions: sparse from 50, the oldest 80 forgotten
    learner = lp.learner
    report = lp.record.reports[-1]
    assert report.sparse and len(learner.posterior) == 200 < len(learner.buffer)
    # the posterior holds the newest accepted transitions, in order, but those since the last cycle
    held = list(learner.posterior) + list(learner.pending)
    assert [tr.t for tr in held] == [tr.t for tr in list(learner.buffer)[-len(held):]]


def test_the_incremental_posterior_equals_a_batch_rebuild_on_the_same_data():
    lp = loop(controller=LQR, seed=4, rule='paper', window=300, exact_max=50, refit_every=1000)
    lp.run(100.0)      # many cycles of add / forget / moved inducing inputs since the last refit
    learner = lp.learner
    assert learner.counts['transitions'] > 300 and not lp.record.reports[-1].refit
    gp = learner.model.gp
    X, S1 = held_out_set(BlimpHeave.realistic(), 100, seed=9)
    before = learner.model.predict(X[:, :2], X[:, 2:])
    S, A, S_next = learner.rows(learner.posterior)
    learner.model.condition(S, A, S_next, inducing=gp.inducing_inputs)
    after = learner.model.predict(X[:, :2], X[:, 2:])
    np.testing.assert_allclose(before[0], after[0], atol=1e-8)
    np.testing.assert_allclose(before[1], after[1], atol=1e-10)


def test_bad_numbers_in_a_transition_are_counted_and_never_enter_the_model():
    lp = loop(controller=LQR, seed=5, rule='paper', exact_max=50)
    lp.run(60.0)
    learner = lp.learner
    n_post = len(learner.posterior) + len(learner.pending)
    s = np.array([0.1, 0.0])
    for bad in (Transition(60.0, np.array([np.nan, 0.0]), np.array([0.1]), s),
                Transition(60.0, s, np.array([np.inf]), s),
                Transition(60.0, s, np.array([0.1]), np.array([1e6, 0.0]))):
        learner.observe(bad)
    assert learner.counts['rejected_transition'] == 3
    assert len(learner.posterior) + len(learner.pending) == n_post
    pub, report = learner.cycle(lp.sim.t + 2.5)
    assert report.model_ok and np.all(np.isfinite(pub.f)) and np.all(np.isfinite(pub.A))


def test_guard_weight_keeps_noise_out_and_lets_a_real_residual_in():
    from blimp_learning.online.guard import GUARD_MIN, guard_weight
    rng = np.random.default_rng(0)
    truth = 0.01 * rng.standard_normal(400)           # the residual the nominal model misses
    r = truth + 0.03 * rng.standard_normal(400)        # what a noisy transition shows of it
    assert guard_weight(list(zip(truth, r, strict=True))) > 0.6      # a GP that learned it
    noise = 0.01 * rng.standard_normal(400)           # a GP residual that is noise
    assert guard_weight(list(zip(noise, r, strict=True))) == 0.0
    assert guard_weight(list(zip(truth, r, strict=True))[:GUARD_MIN - 1]) == 0.0   # too little evidence


def cross_validated_guard(learner):
    """The guard's weights, residual mix and held-out error ÷ nominal recomputed by brute force:
    each fold's GP residual from a copy of the model conditioned (exact) or downdated (sparse)
    without that fold, then per output the matched residual unless the own one leaves less squared
    error by guard_z standard errors of the paired differences, and the squared error left of the
    nominal model's."""
    import copy

    from blimp_learning.online.guard import GUARD_FOLDS, GUARD_WINDOW, guard_weight, matched_residual
    everything = learner.rows(learner.posterior)
    rows = list(learner.posterior)[-GUARD_WINDOW:]
    S, A, S1 = learner.rows(rows)
    first = len(learner.posterior) - len(rows)
    delta = np.empty_like(S1)
    for fold in np.array_split(np.arange(len(rows)), GUARD_FOLDS):
        model = copy.deepcopy(learner.model)
        if learner.sparse:
            model.forget(S[fold], A[fold], S1[fold])
        else:
            keep = np.setdiff1d(np.arange(len(learner.posterior)), first + fold)
            model.condition(*(a[keep] for a in everything))
        delta[fold] = model.gp_mean(S[fold], A[fold])
    nominal = learner.model.mean(S, A)
    delta, r = delta - nominal, S1 - nominal
    weights, mix, ratio = [], [], []
    for i in range(2):
        best = []
        for row in (np.eye(2)[i], matched_residual(learner.config.prior()[1])[i]):
            d = delta @ row
            w = guard_weight(list(zip(d, r[:, i], strict=True)), learner.config.guard_z)
            best.append(((r[:, i] - w * d) ** 2, w, row))
        diff = best[1][0] - best[0][0]        # matched's squared errors less own's, row by row
        own_wins = diff.mean() > learner.config.guard_z * np.std(diff, ddof=1) / np.sqrt(diff.size)
        pick = best[0] if own_wins else best[1]
        weights.append(pick[1])
        mix.append(pick[2])
        ratio.append(np.sum((r[:, i] - pick[1] * (delta @ pick[2])) ** 2) / np.sum(r[:, i] ** 2))
    return np.array(weights), np.array(mix), np.array(ratio)


def test_the_own_residual_replaces_the_matched_one_only_on_significant_evidence():
    from blimp_learning.online.guard import better
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.01, 400)                 # se of the mean: 0.0005
    assert not better(noise - noise.mean() + 0.0002, 1.0)    # own a little better: not by 1 se
    assert better(noise - noise.mean() + 0.002, 1.0)         # by 4 se
    assert not better(noise - noise.mean() + 0.002, 5.0)     # not by 5
    assert not better(noise - noise.mean() - 0.002, 1.0)     # matched better
    assert not better(np.array([1.0]), 1.0)                  # one row: no evidence


@pytest.mark.parametrize('exact_max', [300, 60])
def test_the_guard_weighs_each_output_by_the_posteriors_cross_validation(exact_max):
    # The LQR tracker's flight (ḣ's weight 0.95 at 60 s): on the MPC's (R_away 0.025) ḣ's
    # residual amplitude collapsed in this seed and its weight was still 0 at 60 s (0.93 at 90 s).
    lp = loop(seed=3, rule='paper', length_floor=0.3, exact_max=exact_max, n_inducing=32,
              controller=ControllerConfig(controller='lqr'))
    lp.run(60.0)
    learner = lp.learner
    assert learner.sparse == (len(learner.posterior) > exact_max)
    weights, mix, ratio = cross_validated_guard(learner)
    np.testing.assert_allclose(learner.model.gp_weight, weights, atol=1e-6)
    np.testing.assert_allclose(learner.model.gp_mix, mix, atol=1e-12)
    assert learner.model.gp_weight[1] > 0.3    # ḣ's residual is borne out within a minute
    # the learned ÷ nominal error the learner reports: the same cross-validation's, below 1 for ḣ
    np.testing.assert_allclose(learner.held_out_vs_nominal, ratio, rtol=1e-6)
    assert lp.record.reports[-1].held_out_vs_nominal == tuple(learner.held_out_vs_nominal)
    assert np.all(ratio <= 1.0) and ratio[1] < 0.99


def test_h_learns_from_the_matched_residual():
    from blimp_learning.online.guard import matched_residual
    B0 = np.array([[0.0049], [0.04]])
    P = matched_residual(B0)
    np.testing.assert_allclose(P @ B0, B0)                   # a command error is all matched
    np.testing.assert_allclose(P @ np.array([0.04, -0.0049]), 0.0, atol=1e-15)   # the orthogonal part is not
    # in flight: h's own residual is mostly noise, its matched one (dt/2 x ḣ's) is borne out
    # The LQR tracker's flight: h's matched residual and its weight move with what is flown (the
    # MPC's, seed 1: matched at 120 s with weight 0.30, not at 240 s, again at 300 s).
    # (Seed 1 at 120/180/240/300 s: matched, matched, its own, matched; weight 0.43-0.86.)
    lp = loop(seed=1, controller=ControllerConfig(controller='lqr'), rule='paper', length_floor=0.3)
    for t in (120.0, 180.0):
        lp.run(t - lp.sim.t)
        report = lp.record.reports[-1]
        assert report.gp_matched[0] and report.gp_weight[0] > 0.3, (t, report.gp_weight)
        np.testing.assert_allclose(lp.learner.model.gp_mix[0], P[0])


def test_a_lift_step_is_detected_and_the_learner_starts_over_from_what_was_flown_since():
    from blimp_learning.online.learner import CHANGE_KEEP
    # config/learner.yaml's length floor: without it the GP absorbs the step where it flies
    # within a cycle or two; a threshold below the default makes it fire in this short flight.
    # The LQR tracker's flight: the MPC's (seed 1) raises one alarm in the steady 300 s at this
    # lowered threshold.
    lp = loop(seed=1, controller=ControllerConfig(controller='lqr'), rule='paper', length_floor=0.3,
              change_threshold=4.0)
    learner = lp.learner
    lp.run(200.0)   # the detector is armed after change.WARMUP_BLOCKS blocks of transitions (150 s)
    assert learner.counts['change_detected'] == 0       # steady flight: no alarm
    lp.sim.replace_model(lp.sim.model.replaced(L0=-0.08), keep_lift=False)   # 0.02 N → −0.08 N
    while not learner.counts['change_detected'] and lp.sim.t < 350.0:
        lp.run(2.5)
    assert learner.counts['change_detected'] == 1
    report = next(r for r in lp.record.reports if r.reason.startswith('change detected'))
    assert report.t > 200.0 and report.model_ok
    # the guard's evidence is the posterior's: only transitions flown since the change
    np.testing.assert_allclose(report.gp_weight, cross_validated_guard(learner)[0], atol=1e-6)
    # the posterior holds the newest transitions of that cycle (at least CHANGE_KEEP), none older
    held = list(learner.posterior) + list(learner.pending)
    assert [tr.t for tr in held] == [tr.t for tr in list(learner.buffer)[-len(held):]]
    since = sum(tr.t + learner.config.dt > report.t + 1e-9 for tr in learner.buffer)
    assert CHANGE_KEEP <= len(held) - since < 1000 and len(held) < len(learner.buffer)
    assert all(tr.t >= held[0].t for tr in learner.active) and len(learner.active) >= learner.config.n_initial
    # a new target at once, and the loop goes on
    assert report.reason.endswith(f'keeping the newest {len(held) - since}')
    before = [p for t, p in lp.record.publications if t < report.t][-1]
    after = next(p for t, p in lp.record.publications if t == report.t)
    assert after.model_seq > before.model_seq and not np.array_equal(after.s_star, before.s_star)
    pub, report = learner.cycle(lp.sim.t + 2.5)
    assert report.model_ok and pub is not None and np.all(np.isfinite(pub.f)) and np.all(np.isfinite(pub.A))
