"""The previous command as a model input: the model over [s, a_prev, a] and the learner's option."""
import numpy as np
import pytest

from blimp_learning.evaluation.loop import ClosedLoop, held_out_set, rmse
from blimp_learning.gp import DynamicsModel, LinearMean
from blimp_learning.online.config import LearnerConfig
from blimp_learning.online.learner import OnlineLearner
from blimp_learning.online.previous_action import PreviousActionModel
from blimp_learning.online.transitions import Transition
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

A0, B0 = np.array([[1.0, 0.25], [0.0, 1.0]]), np.array([[0.0049], [0.04]])


def lagging_data(n, rng, a_prev=None):
    """Noise-free transitions of the realistic (lagging) blimp from the steady thrust of a_prev."""
    sim = BlimpHeave.realistic()
    S = rng.uniform([-1.0, -0.5], [1.0, 0.5], (n, 2))
    A = rng.uniform(-1.0, 1.0, (n, 1))
    Ap = rng.uniform(-1.0, 1.0, (n, 1)) if a_prev is None else a_prev(A)
    return S, Ap, A, sim.step(sim.full_state(S, Ap), A, noise_free=True)[:, :2]


def test_with_a_prev_equal_to_a_it_is_the_model_over_s_a():
    # A duplicated input column with length scales √2 L on both is the column with L: with the
    # a-length scale the same for both outputs (cross prefactor 1) the two models are one.
    rng = np.random.default_rng(0)
    S, _, A, S1 = lagging_data(40, rng, a_prev=lambda A: A)
    plain = DynamicsModel(2, 1, output='next', mean=LinearMean(A0, B0), noise_floor=1e-3).fit(S, A, S1)
    p = {k: np.array(v, dtype=float) for k, v in plain.gp.params.items()}
    for key in ('L', 'M'):
        p[key][:, 2] = p[key][0, 2]
    plain.fit(S, A, S1, params=p, optimize=False)
    q = dict(p, L=np.hstack([p['L'][:, :2], np.sqrt(2) * p['L'][:, 2:], np.sqrt(2) * p['L'][:, 2:]]),
             M=np.hstack([p['M'][:, :2], np.sqrt(2) * p['M'][:, 2:], np.sqrt(2) * p['M'][:, 2:]]))
    prev = PreviousActionModel(2, 1, output='next', mean=LinearMean(A0, B0), noise_floor=1e-3)
    prev.fit(S, np.hstack([A, A]), S1, params=q, optimize=False)
    S_t, _, A_t, _ = lagging_data(30, rng, a_prev=lambda A: A)
    m0, v0 = plain.predict(S_t, A_t)
    m1, v1 = prev.predict(S_t, A_t)                       # m columns: the command held
    np.testing.assert_allclose(m1, m0, atol=1e-9)
    np.testing.assert_allclose(v1, v0, atol=1e-9)
    np.testing.assert_allclose(prev.predict(S_t, np.hstack([A_t, A_t]))[0], m0, atol=1e-9)
    Ap, Bp, fp = prev.linearize(S_t[0], A_t[0])
    Aq, Bq, fq = plain.linearize(S_t[0], A_t[0])
    assert Bp.shape == (2, 1)
    np.testing.assert_allclose(Bp, Bq, atol=1e-8)
    np.testing.assert_allclose(Ap, Aq, atol=1e-8)
    np.testing.assert_allclose(fp, fq, atol=1e-9)


def test_the_derivatives_in_a_prev_and_the_published_b_match_finite_differences():
    rng = np.random.default_rng(1)
    S, Ap, A, S1 = lagging_data(60, rng)
    model = PreviousActionModel(2, 1, output='next', mean=LinearMean(A0, B0), noise_floor=1e-3, restarts=0)
    model.fit(S, np.hstack([Ap, A]), S1)
    model.gp_weight = np.array([0.5, 1.0])
    s, a_prev, a, eps = np.array([0.2, -0.1]), -0.3, 0.4, 1e-6
    _, B2, _ = model.inner.linearize(s, [a_prev, a])
    f = lambda ap, aa: model.predict(s, [ap, aa])[0]                      # noqa: E731
    np.testing.assert_allclose(B2[:, 0], (f(a_prev + eps, a) - f(a_prev - eps, a)) / (2 * eps), atol=1e-6)
    np.testing.assert_allclose(B2[:, 1], (f(a_prev, a + eps) - f(a_prev, a - eps)) / (2 * eps), atol=1e-6)
    assert np.max(np.abs(B2[:, 0])) > 1e-3          # the lag makes a_prev matter
    _, B, fa = model.linearize(s, [a])
    held = lambda aa: model.predict(s, [aa])[0]                           # noqa: E731
    np.testing.assert_allclose(B[:, 0], (held(a + eps) - held(a - eps)) / (2 * eps), atol=1e-6)
    np.testing.assert_allclose(fa, f(a, a), atol=1e-12)
    with pytest.raises(ValueError, match='columns'):
        model.predict(s, [0.1, 0.2, 0.3])


def test_previous_action_must_be_a_boolean():
    with pytest.raises(ValueError, match='parameter previous_action'):
        LearnerConfig(previous_action='yes').validate()


def test_a_transition_without_a_prev_never_enters_the_model():
    learner = OnlineLearner(LearnerConfig(previous_action=True))
    s, a = np.array([0.1, 0.0]), np.array([0.2])
    learner.observe(Transition(0.0, s, a, s))                          # after a gap: a_prev None
    learner.observe(Transition(0.25, s, a, s, a_prev=np.array([np.nan])))
    assert learner.counts['no_previous_action'] == 1 and learner.counts['rejected_transition'] == 1
    assert len(learner.buffer) == 0
    learner.observe(Transition(0.5, s, a, s, a_prev=np.array([-0.4])))
    np.testing.assert_array_equal(learner.rows(learner.buffer)[1], [[-0.4, 0.2]])
    off = OnlineLearner(LearnerConfig())
    off.observe(Transition(0.0, s, a, s))
    assert len(off.buffer) == 1 and off.rows(off.buffer)[1].shape == (1, 1)


def loop(seed, **cfg):
    model = BlimpHeave.realistic()
    sim = Simulation(model, [0.0, 0.0], seed, CommandHold([0.0], 1.0))
    config = LearnerConfig(seed=seed, noise_floor=0.01, n_candidates=200, previous_action=True, **cfg)
    return ClosedLoop(sim, config)


def test_the_learner_flies_with_it_publishes_the_contract_and_restores_it(tmp_path):
    lp = loop(seed=2, exact_max=40, n_inducing=16)
    lp.run(60.0)
    learner = lp.learner
    assert learner.fitted and learner.sparse and learner.model.gp.Xt_.shape[1] == 4
    assert learner.counts['no_previous_action'] == 1         # the flight's first transition only
    assert all(tr.a_prev is not None for tr in learner.buffer)
    t, pub = lp.record.publications[-1]
    assert pub.A.shape == (2, 2) and pub.B.shape == (2, 1) and pub.f.shape == (2,)
    assert pub.s_star.shape == (2,) and pub.a_star.shape == (1,)
    assert learner.counts['jacobian_fallback'] < len(lp.record.publications)
    X, S1 = held_out_set(BlimpHeave.realistic(), 50, seed=3)
    assert np.all(np.isfinite(rmse(learner.model, X, S1)))
    path = tmp_path / 'learner.npz'
    learner.save(path)
    back = OnlineLearner(learner.config)
    back.restore(path)
    np.testing.assert_allclose(rmse(back.model, X, S1), rmse(learner.model, X, S1), rtol=1e-9)
    np.testing.assert_array_equal(learner.rows(back.active)[1], learner.rows(learner.active)[1])
    np.testing.assert_array_equal(learner.rows(back.posterior)[1], learner.rows(learner.posterior)[1])
    with pytest.raises(ValueError, match='saved with previous_action True, configured False'):
        OnlineLearner(LearnerConfig(noise_floor=0.01)).restore(path)
    with pytest.raises(ValueError, match='fixed at start-up'):
        learner.reconfigure(LearnerConfig(seed=2, noise_floor=0.01, n_candidates=200, exact_max=40,
                                          n_inducing=16, previous_action=False))


def test_a_rerun_feeds_the_flights_transitions_when_the_learner_rejected_some():
    # A finite foreign command of 5 on the command topic (the pairer holds it; its own transition
    # leaves the box) makes the next transition's a_prev out of range: the learner rejects that
    # one. A bag's re-run feeds, per cycle, as many transitions as the recorded `transitions`
    # count: it must feed the ones the learner saw and reproduce every target.
    from types import SimpleNamespace

    from blimp_learning.bag.recorded import Targets
    from blimp_learning.bag.rerun import Cycle, Transitions, rerun
    from blimp_learning.bag.settings import RunSettings
    lp = loop(seed=3)
    fed, cycles, steps, counts = [], [], [0], []
    observe, cycle, command = lp.learner.observe, lp.learner.cycle, lp.supervisor.command

    def observe_and_keep(tr):
        fed.append(tr)
        observe(tr)

    def cycle_and_count(t):   # the learner node's /diagnostics after the cycle carries the count
        out = cycle(t)
        cycles.append(Cycle(t, lp.learner.counts['transitions']))
        counts.append((lp.learner.counts.copy(), [tr.t for tr in lp.learner.buffer]))
        return out

    def sometimes_foreign(t, s):
        steps[0] += 1
        return np.array([5.0]) if steps[0] % 17 == 0 else command(t, s)

    lp.learner.observe, lp.learner.cycle = observe_and_keep, cycle_and_count
    lp.supervisor.command = sometimes_foreign
    lp.run(40.0)
    assert lp.learner.counts['rejected_transition'] >= 3
    pubs = lp.record.publications
    assert len(pubs) >= 8
    targets = Targets(*(np.array(v) for v in ([t for t, _ in pubs], [t for t, _ in pubs],
                                               [p.model_seq for _, p in pubs], [p.s_star for _, p in pubs],
                                               [p.a_star for _, p in pubs])))
    tr = Transitions(fed, np.array([t.t + lp.learner.config.dt for t in fed]), {})
    rep = rerun(tr, cycles, RunSettings(lp.learner.config), SimpleNamespace(targets=targets), curve=False)
    assert rep.complete and rep.compared == len(pubs)
    assert rep.learner.counts == counts[-1][0]   # at the last cycle
    assert [tr.t for tr in rep.learner.buffer] == counts[-1][1]
