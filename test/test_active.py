"""Information gain and selection rules against predict, refits and brute force."""
import numpy as np
import pytest

from blimp_learning.active import grid_design, information_gain, joint_gain, select
from blimp_learning.gp import MOGP


def random_model(m=2, D=3, n=25, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, D))
    Y = np.column_stack([np.sin(2 * X[:, 0]) + 0.3 * X[:, 2], np.cos(X[:, 1]) * X[:, 2]])[:, :m]
    Y = Y + 0.05 * rng.normal(size=Y.shape)
    params = {'v': rng.uniform(0.3, 1.0, m), 'L': rng.uniform(0.5, 2.0, (m, D)),
              'w': rng.uniform(0.1, 0.5, m), 'M': rng.uniform(0.5, 2.0, (m, D)),
              'noise': rng.uniform(0.05, 0.2, m)}
    gp = MOGP(n_outputs=m).fit(X, Y, params=params, optimize=False)
    return gp, rng.uniform(-1, 1, (300, D))


def test_gain_is_half_log_one_plus_var_over_noise():
    for seed in range(3):
        gp, C = random_model(seed=seed)
        _, var = gp.predict(C)
        expected = 0.5 * np.log(1 + var / gp.params['noise'][None] ** 2)
        np.testing.assert_allclose(information_gain(gp, C), expected, rtol=1e-12)


def test_joint_gain_matches_direct_determinant():
    gp, C = random_model()
    _, cov = gp.predict(C, full_cov=True)
    sn = np.diag(gp.noise_var)
    direct = [0.5 * np.log(np.linalg.det(np.eye(2) + c @ np.linalg.inv(sn))) for c in cov]
    np.testing.assert_allclose(joint_gain(cov, gp.noise_var), direct, rtol=1e-10)


def test_paper_rule_picks_the_max_variance_point_of_each_output():
    gp, C = random_model()
    idx = select(gp, C, k=1, rule='paper')
    _, var = gp.predict(C)
    assert idx[0] == np.argmax(var[:, 0])


@pytest.mark.parametrize('rule', ['paper', 'joint', 'alc', 'mi'])
def test_greedy_batch_conditioning_equals_refit_with_fixed_params(rule):
    """After each pick, the variances the rule sees equal a model refit on the picked points."""
    from blimp_learning.active.select import _Posterior
    gp, C = random_model(seed=3)
    post = _Posterior(gp, C)
    picked = [int(i) for i in select(gp, C, k=3, rule=rule, rng=1)]
    assert len(set(picked)) == 3
    for q in picked:
        post.pick(q)
    X_new = C[picked]
    refit = MOGP(n_outputs=2).fit(np.vstack([gp.X_, X_new]),
                                  np.vstack([gp.Y_, np.zeros((3, 2))]), params=gp.params, optimize=False)
    _, cov = refit.predict(C, full_cov=True)
    np.testing.assert_allclose(post.cov, cov, atol=1e-8)


def test_alc_and_mi_scores_against_brute_force():
    from blimp_learning.active.select import _Posterior
    gp, C = random_model(seed=4)
    ref, cand = C[:40], C[40:60]
    post = _Posterior(gp, cand, ref)
    alc, mi = post.alc(), post.mutual_information()
    sn = np.diag(gp.noise_var)
    w = 1 / gp.noise_var
    _, var_ref = gp.predict(ref)
    for c in range(0, 20, 7):
        X1 = np.vstack([gp.X_, cand[c:c + 1]])
        after = MOGP(n_outputs=2).fit(X1, np.vstack([gp.Y_, [[0, 0]]]), params=gp.params, optimize=False)
        _, var_after = after.predict(ref)
        assert alc[c] == pytest.approx(np.sum((var_ref - var_after) * w), rel=1e-6)
        X2 = np.vstack([gp.X_, ref])
        given_ref = MOGP(n_outputs=2).fit(X2, np.vstack([gp.Y_, np.zeros((40, 2))]), params=gp.params,
                                          optimize=False)
        _, c_a = gp.predict(cand[c:c + 1], full_cov=True)
        _, c_ar = given_ref.predict(cand[c:c + 1], full_cov=True)
        expected = 0.5 * (np.linalg.slogdet(c_a[0] + sn)[1] - np.linalg.slogdet(c_ar[0] + sn)[1])
        assert mi[c] == pytest.approx(expected, rel=1e-6)


def test_grid_design_covers_the_box_and_grid_rule_spreads():
    lo, hi = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 1.0])
    G = grid_design(lo, hi, 20)
    assert len(G) == 27
    np.testing.assert_array_equal(G.min(axis=0), lo)
    np.testing.assert_array_equal(G.max(axis=0), hi)
    assert len(np.unique(G, axis=0)) == 27
    gp, _ = random_model()
    idx = select(gp, G, k=27, rule='grid')
    assert sorted(idx.tolist()) == list(range(27))     # a permutation: every lattice point once


def test_random_rule_is_reproducible_and_rules_are_validated():
    gp, C = random_model()
    a = select(gp, C, k=5, rule='random', rng=7)
    b = select(gp, C, k=5, rule='random', rng=7)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match='rule must be one of'):
        select(gp, C, rule='nope')
    with pytest.raises(ValueError, match='k must be'):
        select(gp, C, k=0)


def test_flight_time_follows_the_bang_bang_profile():
    from blimp_learning.active.flight import flight_time
    acc, v_max = 0.16, 0.6
    at_rest = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.3], [0.0, 0.0, 0.0]])
    t = flight_time([0.0, 0.0], at_rest, acc, v_max)
    # 0.5 m from rest to rest, never reaching v_max (v_max²/acc = 2.25 m): 2·sqrt(d/acc)
    np.testing.assert_allclose(t, [2 * np.sqrt(0.5 / acc), 2 * np.sqrt(0.5 / acc), 0.0])
    far = flight_time([0.0, 0.0], np.array([[4.0, 0.0, 0.0]]), acc, v_max)
    np.testing.assert_allclose(far, 4.0 / v_max + v_max / acc)      # accelerate, cruise, brake
    # arriving at speed at the start needs a run-up from 0.4²/(2 acc) = 0.5 m behind it
    fast = flight_time([0.0, 0.0], np.array([[0.0, 0.4, 0.0]]), acc, v_max)
    np.testing.assert_allclose(fast, 2 * np.sqrt(0.5 / acc) + 0.4 / acc)
    # moving away from a target first costs the stop
    assert flight_time([0.0, -0.3], at_rest[:1], acc, v_max) > t[0]


def test_flight_rule_prefers_the_informative_target_it_can_reach():
    from blimp_learning.active.flight import flight_select
    from blimp_learning.gp import MOGP
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.2, 0.2, (30, 3))
    gp = MOGP(2, restarts=0).fit(X, np.c_[X[:, 0], X[:, 1]] + 0.01 * rng.standard_normal((30, 2)))
    cand = np.array([[0.0, 0.0, 0.0],      # where the data is: little to learn
                     [-0.9, 0.0, 0.9],     # unexplored, far from the blimp
                     [0.9, 0.0, 0.9]])     # unexplored as much, next to the blimp
    q, score = flight_select(gp, cand, [0.8, 0.0], acc=0.16, v_max=0.6, t0=2.5)
    assert q == 2 and score > 0
    q, _ = flight_select(gp, cand, [-0.8, 0.0], acc=0.16, v_max=0.6, t0=2.5)
    assert q == 1


def test_the_default_rule_is_alc_as_measured_across_systems():
    from blimp_learning.active import DEFAULT_RULE
    gp, C = random_model()
    default = select(gp, C, k=4, rng=3)
    np.testing.assert_array_equal(default, select(gp, C, k=4, rule='alc', rng=3))
    # Not the rule it replaced: MI picks other points from the same reference set.
    assert not np.array_equal(default, select(gp, C, k=4, rule='mi', rng=3))
    assert DEFAULT_RULE == 'alc'
