"""The offline ActiveLearner (Algorithm 1): stops, refit cadence, pools, reproducibility by seed."""
import copy

import numpy as np
import pytest

from blimp_learning.active import ActiveLearner, grid_design, select
from blimp_learning.gp import MOGP, DynamicsModel
from blimp_sim.dynamics import BlimpHeave, CartPole

SIM = BlimpHeave.paper()


# Hyperparameters of a delta model of the paper blimp (data units), roughly what a fit finds:
# tests of the loop's logic condition on them instead of optimising (the optimiser has its tests).
PARAMS = {'v': np.array([0.1, 1.0]), 'L': np.array([[20.0, 2.0, 3.0], [20.0, 2.0, 2.0]]),
          'w': np.array([0.02, 0.2]), 'M': np.array([[20.0, 2.0, 3.0], [20.0, 2.0, 2.0]]),
          'noise': np.array([0.01, 0.01])}


class FixedModel(DynamicsModel):
    """A DynamicsModel whose 'refit' conditions on PARAMS: the loop without the optimiser's cost."""

    def fit(self, S, A, S_next):
        self.n_fits = getattr(self, 'n_fits', 0) + 1
        return super().fit(S, A, S_next, params=PARAMS, optimize=False)


def make_model(fitted=False):
    if fitted:
        return DynamicsModel(2, 1, output='delta', restarts=0, noise_floor=[0.01, 0.01], max_iter=30)
    return FixedModel(2, 1, output='delta', noise_floor=[0.01, 0.01])


def problem(seed=0, n_cand=150):
    rng = np.random.default_rng(seed)
    X0 = SIM.box.sample(4, rng)
    Y0 = SIM.transitions(X0, rng=rng)
    C = SIM.box.sample(n_cand, rng)
    Xt = SIM.box.sample(100, rng)
    return X0, Y0, C, {'test': (Xt, SIM.transitions(Xt, noise_free=True))}


def observe(X, rng):
    return SIM.transitions(X, rng=rng)


def learner(rule, seed=0, budget=12, fitted=False, **kw):
    X0, Y0, C, tests = problem()
    al = ActiveLearner(make_model(fitted), C, observe, rule=rule, budget=budget, test_sets=tests, seed=seed,
                       **kw)
    al.run(X0, Y0)
    return al


@pytest.mark.parametrize('rule, fitted', [('random', False), ('mi', False), ('paper', True)])
def test_the_loop_is_reproducible_by_seed(rule, fitted):
    a, b = learner(rule, seed=3, fitted=fitted, budget=10), learner(rule, seed=3, fitted=fitted, budget=10)
    assert a.picked_ == b.picked_
    np.testing.assert_array_equal(a.Y_, b.Y_)           # the same observation noise
    for ra, rb in zip(a.history, b.history, strict=True):
        np.testing.assert_array_equal(ra['rmse']['test'], rb['rmse']['test'])
        assert ra['max_gain'] == rb['max_gain']
    c = learner(rule, seed=4, budget=10)
    assert not np.array_equal(a.Y_, c.Y_)               # another seed: other noise (and picks)


def test_budget_stop_history_and_picks():
    al = learner('paper', budget=12)
    assert al.stop_reason == 'budget'
    # The paper rule adds one point per output per iteration: 4, 6, 8, 10, 12.
    assert [r['n_points'] for r in al.history] == [4, 6, 8, 10, 12]
    assert len(al.picked_) == 8 == len(set(al.picked_))
    np.testing.assert_array_equal(al.X_[4:], al.candidates[al.picked_])
    assert not al.available_[al.picked_].any() and al.available_.sum() == len(al.candidates) - 8
    for r in al.history:
        assert set(r) == {'n_points', 'max_gain', 'fit_time', 'refit', 'rmse'}
        assert r['rmse']['test'].shape == (2,) and np.all(r['rmse']['test'] > 0)
        assert r['max_gain'] > 0 and r['fit_time'] >= 0


def test_refit_every_k_points_and_add_in_between():
    al = learner('random', budget=13, refit_every=4)
    F = False
    assert [r['refit'] for r in al.history] == [True, F, F, F, True, F, F, F, True, F]
    assert al.model.n_fits == 3
    # A schedule of sizes instead (the paper rule adds 2 points per iteration: 4, 6, ..., 14).
    sched = learner('paper', budget=14, refit_at=(7, 10))
    assert [r['n_points'] for r in sched.history if r['refit']] == [4, 8, 10]
    # After the last refit (at 12 points) ``add`` held the params: equal to a fixed-params fit on all rows.
    al = learner('random', budget=13, refit_every=4, fitted=True)
    assert al.model.gp.n_evals_ > 0                     # the refit at 12 points optimised
    gp = al.model.gp
    n = al.model.n_state
    fixed = copy.deepcopy(gp).fit(al.X_, al.Y_ - al.X_[:, :n], params=gp.params, optimize=False)
    Xt = al.test_sets['test'][0]
    np.testing.assert_allclose(gp.predict(Xt)[0], fixed.predict(Xt)[0], atol=1e-9)


def test_threshold_stop_and_exhausted_pool():
    al = learner('mi', threshold=1e6)
    assert al.stop_reason == 'threshold' and len(al.history) == 1 and len(al.X_) == 4
    X0, Y0, C, tests = problem()
    small = ActiveLearner(make_model(), C[:5], observe, rule='joint', budget=50, test_sets=tests)
    small.run(X0, Y0)
    assert small.stop_reason == 'exhausted' and len(small.X_) == 9 and sorted(small.picked_) == list(range(5))


def test_a_pool_of_recorded_next_states_is_used_as_given():
    X0, Y0, C, tests = problem()
    pool = SIM.transitions(C, rng=np.random.default_rng(9))
    al = ActiveLearner(make_model(), C, pool, rule='alc', budget=10, test_sets=tests)
    al.run(X0, Y0)
    np.testing.assert_array_equal(al.Y_[4:], pool[al.picked_])
    with pytest.raises(ValueError, match='pool of next states'):
        ActiveLearner(make_model(), C, pool[:-1], rule='alc')
    with pytest.raises(ValueError, match='batch and refit_every'):
        ActiveLearner(make_model(), C, observe, refit_every=0)


def test_learning_reduces_the_test_error():
    al = learner('random', budget=40)
    first, last = al.history[0]['rmse']['test'], al.history[-1]['rmse']['test']
    assert np.all(last < 0.5 * first)


def test_grid_rule_on_the_cartpole_lattice_reaches_every_face_of_the_box():
    box = CartPole.paper().box
    G = grid_design(box.low, box.high, 1000)
    rng = np.random.default_rng(0)
    X = box.sample(8, rng)
    gp = MOGP(n_outputs=1).fit(X, X[:, :1], optimize=False)
    picked = G[select(gp, G, k=32, rule='grid')]
    for d in range(box.dim):
        assert picked[:, d].min() == box.low[d] and picked[:, d].max() == box.high[d]
    # Covering radius: every lattice point is within one lattice step (box-scaled, max-norm) of a
    # training point, where 32 random lattice points leave points two steps away.
    def scaled(A):
        return (A - box.low) / (box.high - box.low)

    def cover(P):
        return np.max(np.min(np.max(np.abs(scaled(G)[:, None] - scaled(P)[None]), axis=-1), axis=1))

    assert cover(np.vstack([X, picked])) <= 1 / 3 + 1e-9
    assert cover(np.vstack([X, G[rng.choice(len(G), 32, replace=False)]])) > 1 / 3 + 1e-9


def test_the_loop_without_a_rule_runs_the_default_alc():
    default, alc = learner(None, seed=2), learner('alc', seed=2)
    assert default.batch == alc.batch == 1
    assert default.picked_ == alc.picked_
    assert default.picked_ != learner('mi', seed=2).picked_
