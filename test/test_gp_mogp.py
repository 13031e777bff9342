"""MOGP core: likelihood and gradient, predictions against independent GPs, add, save, errors."""
import numpy as np
import pytest
from scipy.linalg import LinAlgError
from scipy.stats import multivariate_normal
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF
from sklearn.gaussian_process.kernels import ConstantKernel as C

from blimp_learning.gp import MOGP
from blimp_learning.gp import fit as gp_fit
from blimp_learning.gp import mogp as mogp_module
from blimp_learning.gp.fit import WARM_MAX_ITER
from blimp_learning.gp.kernel import TrainCovariance, cross_cov
from blimp_learning.gp.linalg import cholesky


def random_params(rng, m, D, coupled=True):
    return {'v': rng.uniform(0.5, 1.5, m) if coupled else np.zeros(m),
            'L': rng.uniform(0.5, 2.0, (m, D)), 'w': rng.uniform(0.3, 1.0, m),
            'M': rng.uniform(0.5, 2.0, (m, D)), 'noise': rng.uniform(0.1, 0.3, m)}


def heterotopic(rng, n, m, D, frac_missing=0.3):
    X = rng.uniform(-2, 2, (n, D))
    Y = np.column_stack([np.sin(X @ rng.normal(size=D)) + 0.1 * rng.normal(size=n) for _ in range(m)])
    Y[rng.random((n, m)) < frac_missing] = np.nan
    return X, Y


def pair_cov(p, A, B):
    """Noise-free covariance of docs/architecture.md §5 between lists of (x, output) pairs, term by term."""
    K = np.zeros((len(A), len(B)))
    for a, (x, i) in enumerate(A):
        for b, (z, j) in enumerate(B):
            d = x - z
            S = p['L'][i] ** 2 + p['L'][j] ** 2
            pref = np.prod(np.sqrt(2 * p['L'][i] * p['L'][j] / S))
            K[a, b] = p['v'][i] * p['v'][j] * pref * np.exp(-np.sum(d ** 2 / S))
            if i == j:
                K[a, b] += p['w'][i] ** 2 * np.exp(-0.5 * np.sum(d ** 2 / p['M'][i] ** 2))
    return K


def formula_K(p, X, Y):
    """K of docs/architecture.md §5 (noise included) for the observed entries, and their values."""
    pairs = [(r, i) for i in range(Y.shape[1]) for r in range(len(X)) if np.isfinite(Y[r, i])]
    K = pair_cov(p, [(X[r], i) for r, i in pairs], [(X[r], i) for r, i in pairs])
    K[np.diag_indices_from(K)] += [p['noise'][i] ** 2 for _, i in pairs]
    return K, np.array([Y[r, i] for r, i in pairs])


@pytest.mark.parametrize('m,D', [(2, 3), (4, 2)])
def test_lml_gradient_matches_central_differences(m, D):
    rng = np.random.default_rng(m)
    X, Y = heterotopic(rng, 25, m, D)
    for trial in range(2):
        model = MOGP(n_outputs=m, normalize=bool(trial)).fit(X, Y, params=random_params(rng, m, D),
                                                               optimize=False)
        theta = model.theta_ + rng.normal(scale=0.3, size=model.theta_.size)
        f, g = model.log_marginal_likelihood(theta, eval_gradient=True)
        h = 1e-5
        lml = model.log_marginal_likelihood
        fd = np.array([(lml(theta + h * e) - lml(theta - h * e)) / (2 * h) for e in np.eye(theta.size)])
        assert np.max(np.abs(g - fd) / np.maximum(np.abs(g), 1e-2)) < 1e-5
        assert np.isclose(f, model.log_marginal_likelihood(theta))


def test_lml_is_the_exact_formula_without_normalize():
    rng = np.random.default_rng(3)
    X, Y = heterotopic(rng, 20, 3, 2)
    p = random_params(rng, 3, 2)
    model = MOGP(n_outputs=3, normalize=False).fit(X, Y, params=p, optimize=False)
    K, y = formula_K(p, X, Y)
    assert np.isclose(model.log_marginal_likelihood(), multivariate_normal(np.zeros(len(y)), K).logpdf(y),
                      rtol=1e-10)
    for k in p:
        np.testing.assert_allclose(model.params[k], p[k], rtol=1e-12)


def test_normalize_reports_params_in_data_units():
    rng = np.random.default_rng(4)
    X, Y = heterotopic(rng, 30, 2, 3)
    X, Y = 50 * X + 3, 7 * Y - 2
    p = random_params(rng, 2, 3)
    p['L'] *= 50
    p['M'] *= 50
    for k in ('v', 'w', 'noise'):
        p[k] = 7 * p[k]
    a = MOGP(normalize=True).fit(X, Y, params=p, optimize=False)
    b = MOGP(normalize=False).fit(X, Y - a.y_mean_, params=p, optimize=False)
    for k in p:
        np.testing.assert_allclose(a.params[k], p[k], rtol=1e-12)
    Xs = rng.uniform(-100, 100, (10, 3))
    np.testing.assert_allclose(a.predict(Xs)[0], b.predict(Xs)[0] + a.y_mean_, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.predict(Xs)[1], b.predict(Xs)[1], rtol=1e-9, atol=1e-12)
    assert np.isclose(a.log_marginal_likelihood(), b.log_marginal_likelihood(), rtol=1e-10)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(5)
    X, Y = heterotopic(rng, 40, 2, 3)
    model = MOGP().fit(X, Y, params=random_params(rng, 2, 3), optimize=False)
    h = 1e-5
    for x in rng.uniform(-2, 2, (3, 3)):
        mean = [model.predict(np.array([x + h * e, x - h * e]))[0] for e in np.eye(3)]
        fd = np.column_stack([(mp - mm) / (2 * h) for mp, mm in mean])
        np.testing.assert_allclose(model.jacobian(x), fd, atol=1e-6 * max(1, np.abs(fd).max()))
    assert model.jacobian(X[:4]).shape == (4, 2, 3)


def plain_se_gp(X, y, Xs, amp, ell, noise):
    def k(A, B):
        return amp ** 2 * np.exp(-0.5 * (((A[:, None, :] - B[None]) / ell) ** 2).sum(-1))
    Kxx = k(X, X) + noise ** 2 * np.eye(len(X))
    Ks = k(Xs, X)
    mean = Ks @ np.linalg.solve(Kxx, y)
    var = amp ** 2 - np.einsum('ij,ji->i', Ks, np.linalg.solve(Kxx, Ks.T))
    return mean, var


@pytest.mark.parametrize('normalize', [False, True])
def test_single_output_equals_plain_gp_and_sklearn(normalize):
    rng = np.random.default_rng(6)
    X = rng.uniform(-2, 2, (30, 2))
    y = np.sin(X[:, 0]) * X[:, 1] + 0.05 * rng.normal(size=30)
    Xs = rng.uniform(-2.5, 2.5, (20, 2))
    amp, ell, noise = 1.3, np.array([0.7, 1.4]), 0.1
    p = {'v': np.zeros(1), 'L': ell[None], 'w': np.array([amp]), 'M': ell[None], 'noise': np.array([noise])}
    for coupled in (False, True):
        model = MOGP(n_outputs=1, normalize=normalize, coupled=coupled).fit(X, y[:, None], params=p,
                                                                             optimize=False)
        mean, var = model.predict(Xs)
        off = y.mean() if normalize else 0.0
        ref_mean, ref_var = plain_se_gp(X, y - off, Xs, amp, ell, noise)
        np.testing.assert_allclose(mean[:, 0], ref_mean + off, atol=1e-8)
        np.testing.assert_allclose(var[:, 0], ref_var, atol=1e-8)
        sk = GaussianProcessRegressor(C(amp ** 2, 'fixed') * RBF(ell, 'fixed'), alpha=noise ** 2,
                                      optimizer=None).fit(X, y - off)
        sk_mean, sk_std = sk.predict(Xs, return_std=True)
        np.testing.assert_allclose(mean[:, 0], sk_mean + off, atol=1e-8)
        np.testing.assert_allclose(var[:, 0], sk_std ** 2, atol=1e-8)


def test_one_output_with_shared_source_is_a_sum_of_two_se_kernels():
    rng = np.random.default_rng(7)
    X = rng.uniform(-2, 2, (25, 3))
    y = np.cos(X).sum(1)
    p = {'v': np.array([0.8]), 'L': np.array([[0.5, 1.0, 2.0]]), 'w': np.array([0.6]),
         'M': np.array([[2.0, 1.5, 0.4]]), 'noise': np.array([0.2])}
    model = MOGP(n_outputs=1, normalize=False).fit(X, y, params=p, optimize=False)
    kern = C(0.64, 'fixed') * RBF(p['L'][0], 'fixed') + C(0.36, 'fixed') * RBF(p['M'][0], 'fixed')
    sk = GaussianProcessRegressor(kern, alpha=0.04, optimizer=None).fit(X, y)
    Xs = rng.uniform(-2, 2, (15, 3))
    mean, var = model.predict(Xs)
    sk_mean, sk_std = sk.predict(Xs, return_std=True)
    np.testing.assert_allclose(mean[:, 0], sk_mean, atol=1e-8)
    np.testing.assert_allclose(var[:, 0], sk_std ** 2, atol=1e-8)


def test_prior_variance_and_positive_definiteness():
    rng = np.random.default_rng(8)
    m, D = 4, 5
    X, Y = heterotopic(rng, 30, m, D)
    for _ in range(5):
        p = random_params(rng, m, D)
        p['L'] = np.exp(rng.uniform(-1.5, 1.5, (m, D)))
        model = MOGP(n_outputs=m, normalize=False).fit(X, Y, params=p, optimize=False)
        far = np.full((1, D), 1e4)
        _, var = model.predict(far, include_noise=True)
        np.testing.assert_allclose(var[0], p['v'] ** 2 + p['w'] ** 2 + p['noise'] ** 2, rtol=1e-12)
        K = cross_cov(p, model.Xt_, model.t_, model.Xt_, model.t_)
        assert np.linalg.eigvalsh(K + np.diag(p['noise'][model.t_] ** 2)).min() > 0
        _, cov = model.predict(X[:5], full_cov=True)
        assert np.all(np.linalg.eigvalsh(cov) > -1e-12)
        np.testing.assert_allclose(np.diagonal(cov, axis1=1, axis2=2), model.predict(X[:5])[1], atol=1e-12)


def test_train_covariance_equals_cross_cov():
    """The GEMM-expanded cross-covariance prediction uses, against cross_cov's distance matrices."""
    rng = np.random.default_rng(21)
    m, D = 4, 5
    X, t = rng.uniform(-2, 2, (40, D)), rng.permutation(np.arange(40) % m)   # pairs not grouped
    Z = np.vstack([rng.uniform(-3, 3, (30, D)), X[:5], np.full((1, D), 50.0)])
    for case in range(4):
        p = random_params(rng, m, D, coupled=case != 1)
        p['L'] = np.exp(rng.uniform(-2, 2, (m, D)))
        if case == 2:
            p['w'][1] = 0.0
        if case == 3:
            p['v'][2] = 0.0
        ref = cross_cov(p, np.tile(Z, (m, 1)), np.repeat(np.arange(m), len(Z)), X, t)
        K = TrainCovariance(p, X, t)(Z).reshape(m * len(Z), len(X))
        np.testing.assert_allclose(K, ref, rtol=1e-11, atol=1e-300)


def test_predict_equals_the_formula_across_blocks(monkeypatch):
    """Mean, variance and cross-covariance against K⁻¹ written out, over several predict blocks."""
    monkeypatch.setattr(mogp_module, 'PREDICT_BLOCK', 7)
    rng = np.random.default_rng(22)
    m, D = 3, 2
    X, Y = heterotopic(rng, 24, m, D)
    p = random_params(rng, m, D)
    p['w'][2], p['v'][1] = 0.0, 0.0
    model = MOGP(n_outputs=m, normalize=False).fit(X[:16], Y[:16], params=p, optimize=False)
    model.add(X[16:], Y[16:])                     # added pairs follow in arrival order
    K, y = formula_K(p, X, Y)
    pairs = [(X[r], i) for i in range(m) for r in range(len(X)) if np.isfinite(Y[r, i])]
    Xs = np.vstack([rng.uniform(-2.5, 2.5, (19, D)), [[40.0, -40.0]]])   # 3 blocks, the last partial
    mean, cov = model.predict(Xs, full_cov=True)
    _, var = model.predict(Xs)
    for n, x in enumerate(Xs):
        ks = pair_cov(p, [(x, i) for i in range(m)], pairs)
        kss = pair_cov(p, [(x, i) for i in range(m)], [(x, i) for i in range(m)])
        np.testing.assert_allclose(mean[n], ks @ np.linalg.solve(K, y), atol=1e-9)
        np.testing.assert_allclose(cov[n], kss - ks @ np.linalg.solve(K, ks.T), atol=1e-9)
        np.testing.assert_allclose(var[n], np.diag(cov[n]), atol=1e-12)
    np.testing.assert_allclose(var[-1], p['v'] ** 2 + p['w'] ** 2, rtol=1e-12)   # far: the prior


def test_posterior_cov_agrees_with_predict():
    rng = np.random.default_rng(9)
    X, Y = heterotopic(rng, 30, 2, 3)
    model = MOGP().fit(X, Y, params=random_params(rng, 2, 3), optimize=False)
    Xs = rng.uniform(-2, 2, (6, 3))
    P = model.posterior_cov(Xs)
    _, cov = model.predict(Xs, full_cov=True)
    np.testing.assert_allclose(P[np.arange(6), :, np.arange(6), :], cov, atol=1e-12)
    np.testing.assert_allclose(P, model.posterior_cov(Xs, Xs), atol=1e-12)


@pytest.mark.parametrize('normalize', [False, True])
def test_add_equals_refit_with_fixed_params(normalize):
    rng = np.random.default_rng(10)
    X, Y = heterotopic(rng, 40, 2, 3)
    p = random_params(rng, 2, 3)
    inc = MOGP(normalize=normalize).fit(X[:30], Y[:30], params=p, optimize=False)
    for lo, hi in ((30, 31), (31, 35), (35, 40)):
        inc.add(X[lo:hi], Y[lo:hi])
    if normalize:   # a fitted model keeps its standardisation when only conditioning
        ref = MOGP(normalize=True).fit(X[:30], Y[:30], params=p, optimize=False)
        ref.fit(X, Y, params=p, optimize=False)
    else:
        ref = MOGP(normalize=False).fit(X, Y, params=p, optimize=False)
    Xs = rng.uniform(-2, 2, (25, 3))
    for a, b in zip(inc.predict(Xs, full_cov=True), ref.predict(Xs, full_cov=True), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-8)
    assert np.isclose(inc.log_marginal_likelihood(), ref.log_marginal_likelihood(), rtol=1e-10)
    np.testing.assert_allclose(inc.jacobian(Xs[0]), ref.jacobian(Xs[0]), atol=1e-8)


def test_fit_improves_likelihood_and_coupled_nests_independent():
    rng = np.random.default_rng(11)
    X = rng.uniform(-2, 2, (40, 2))
    f = np.sin(X[:, 0]) + 0.5 * X[:, 1]
    Y = np.column_stack([f, f + 0.3 * np.cos(X[:, 1])]) + 0.05 * rng.normal(size=(40, 2))
    Y[::3, 0] = np.nan
    indep = MOGP(coupled=False).fit(X, Y)
    coupled = MOGP(coupled=True).fit(X, Y)
    assert np.all(indep.params['v'] == 0)
    assert indep.last_fit_ok_ and coupled.last_fit_ok_
    assert coupled.log_marginal_likelihood() >= indep.log_marginal_likelihood() - 1e-6
    start = MOGP().fit(X, Y, params=coupled.params, optimize=False).log_marginal_likelihood()
    assert MOGP().fit(X, Y, params=random_params(rng, 2, 2), optimize=False).log_marginal_likelihood() < start
    # A warm refit never loses likelihood.
    assert coupled.fit(X, Y).log_marginal_likelihood() >= start - 1e-6
    assert coupled.noise_var.shape == (2,)
    assert np.all(coupled.params['noise'] >= 1e-3 * np.nanstd(Y, axis=0) * (1 - 1e-9))


def test_noise_floor_is_respected():
    rng = np.random.default_rng(12)
    X = rng.uniform(-2, 2, (30, 1))
    Y = np.column_stack([np.sin(X[:, 0]), np.cos(X[:, 0])])   # noise-free: σ runs to the floor
    model = MOGP(noise_floor=[0.01, 0.02], restarts=0).fit(X, Y)
    assert np.all(model.params['noise'] >= np.array([0.01, 0.02]) * (1 - 1e-9))


def test_length_floor_bounds_every_length_scale():
    """Few noisy points of a smooth function: without the floor ML fits length scales far below
    the data's spacing; with it, every L and M stays at or above the floor (data units)."""
    rng = np.random.default_rng(23)
    X = rng.uniform([-1, -0.6, -1], [1, 0.6, 1], (40, 3))
    Y = np.column_stack([0.005 * X[:, 2], -0.03 * X[:, 1] * np.abs(X[:, 1])]) + rng.normal(0, 0.015, (40, 2))
    floor = np.array([1.0, 0.6, 1.0])
    free = MOGP(noise_floor=0.01, restarts=1).fit(X, Y)
    held = MOGP(noise_floor=0.01, restarts=1, length_floor=floor).fit(X, Y)
    shortest = [min(np.min(m.params['L'] / floor), np.min(m.params['M'] / floor)) for m in (free, held)]
    assert shortest[0] < 0.5            # the failure the floor is for (measured: 0.07)
    assert shortest[1] >= 1 - 1e-9
    assert held.log_marginal_likelihood() <= free.log_marginal_likelihood() + 1e-6   # a constraint
    with pytest.raises(ValueError, match='length_floor'):
        MOGP(length_floor=[-1.0, 0.0, 0.0]).fit(X, Y)


def test_amplitude_floor_keeps_the_model_uncertain_where_it_has_no_data():
    """Noise about a constant, all in one corner of the box, length scales held at the learner's
    floor: ML drives the amplitudes to their bound and the model reads certain across the box;
    with the floor, its std far from the data is at least the floor × the output's std, and near
    the data it is still the noise's share."""
    rng = np.random.default_rng(25)
    X = rng.uniform([-1, -0.6, 0.5], [-0.5, 0.0, 1.0], (40, 3))
    Y = 0.01 + rng.normal(0, 0.03, (40, 2))
    far = np.array([[1.0, 0.6, -1.0]])
    kw = dict(noise_floor=0.01, restarts=1, length_floor=[0.6, 0.36, 0.6])
    free = MOGP(**kw).fit(X, Y)
    held = MOGP(amplitude_floor=0.3, **kw).fit(X, Y)
    sd_free, sd_held = (np.sqrt(m.predict(far)[1][0]) for m in (free, held))
    assert np.all(sd_free < 0.05 * Y.std(axis=0))            # the failure the floor is for
    assert np.all(sd_held >= 0.3 * Y.std(axis=0) * (1 - 1e-6))
    assert np.all(held.params['w'] >= 0.3 * Y.std(axis=0) * (1 - 1e-9))
    near = np.sqrt(held.predict(X.mean(axis=0, keepdims=True))[1][0])
    assert np.all(near < 0.5 * sd_held)
    assert held.log_marginal_likelihood() <= free.log_marginal_likelihood() + 1e-6   # a constraint
    with pytest.raises(ValueError, match='amplitude_floor'):
        MOGP(amplitude_floor=1.5)


def test_length_ceiling_bounds_the_action_length_and_keeps_its_far_end_uncertain():
    """An output whose dependence on the action is below the noise, the action mostly forward: ML
    makes it one smooth function across the action's range (length scale far beyond the range,
    measured 330) and reads sure at a = −1; held at one range, the model is less sure there."""
    rng = np.random.default_rng(28)
    X = rng.uniform([-1, -0.6, -1], [1, 0.6, 1], (80, 3))
    X[:70, 2] = rng.uniform(0.3, 1.0, 70)
    Y = np.column_stack([0.002 * X[:, 2], 0.01 * np.minimum(X[:, 2], 0)]) + rng.normal(0, 0.02, (80, 2))
    kw = dict(noise_floor=0.01, restarts=1, length_floor=[0.6, 0.36, 0.6])
    free = MOGP(**kw).fit(X, Y)
    held = MOGP(length_ceiling=[np.inf, np.inf, 2.0], **kw).fit(X, Y)
    assert free.params['M'][0, 2] > 4.0                    # the failure the ceiling is for
    for key in ('L', 'M'):
        assert np.all(held.params[key][:, 2] <= 2.0 * (1 + 1e-9))
    far = np.array([[0.0, 0.0, -1.0]])
    assert held.predict(far)[1][0, 0] > 1.5 * free.predict(far)[1][0, 0]
    assert held.log_marginal_likelihood() <= free.log_marginal_likelihood() + 1e-6   # a constraint
    with pytest.raises(ValueError, match='length_ceiling'):
        MOGP(length_ceiling=[1.0, 0.0, 1.0])


def test_failed_optimisation_keeps_last_good_params(monkeypatch):
    rng = np.random.default_rng(13)
    X, Y = heterotopic(rng, 30, 2, 2)
    model = MOGP(restarts=0).fit(X, Y)
    good = model.params
    monkeypatch.setattr(mogp_module.MarginalLikelihood, '__call__',
                        lambda self, theta, eval_gradient=False: (np.nan, theta * np.nan) if eval_gradient
                        else np.nan)
    with pytest.warns(RuntimeWarning, match='keeping the last good params'):
        model.fit(X, Y)
    assert not model.last_fit_ok_
    for k in good:
        np.testing.assert_allclose(model.params[k], good[k], rtol=1e-12)
    assert np.all(np.isfinite(model.predict(X)[0]))


def test_cholesky_escalates_jitter():
    A = np.ones((5, 5))  # rank one
    c, used = cholesky(A)
    assert used > 0 and np.all(np.isfinite(np.tril(c)))


def test_cholesky_rejects_non_finite_covariance():
    A = np.eye(4)
    A[2, 1] = np.nan   # lower triangle: LAPACK itself would return a NaN factor, not fail
    with pytest.raises(LinAlgError):
        cholesky(A)


def test_nested_start_keeps_each_outputs_covariance():
    # The coupled start built from the independent fit changes only the cross-covariances.
    rng = np.random.default_rng(17)
    p = random_params(rng, 3, 2, coupled=False)
    p['L'] = p['M'].copy()
    nested = gp_fit.nested(p)
    assert np.all(nested['v'] > 0)
    X = rng.uniform(-2, 2, (12, 2))
    for i in range(3):
        t = np.full(12, i)
        np.testing.assert_allclose(cross_cov(nested, X, t, X, t), cross_cov(p, X, t, X, t), rtol=1e-12)
    t = np.repeat([0, 1], 6)
    assert np.abs(cross_cov(nested, X, t, X, t)[:6, 6:]).max() > 0.01


def test_warm_only_refit_is_short_and_never_loses_likelihood():
    rng = np.random.default_rng(18)
    X, Y = heterotopic(rng, 44, 2, 2, frac_missing=0.1)
    model = MOGP(restarts=0).fit(X[:40], Y[:40])
    full_evals = model.n_evals_
    snap = model.params
    at_snap = MOGP().fit(X, Y, params=snap, optimize=False)
    model.fit(X, Y, params=snap, warm_only=True)
    assert model.last_fit_ok_
    assert model.log_marginal_likelihood() >= at_snap.log_marginal_likelihood() - 1e-9
    # A capped L-BFGS-B run: far fewer evaluations than the cold fit's starts.
    assert 1 <= model.n_evals_ <= 3 * WARM_MAX_ITER < full_evals


X3 = np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 0.0]])


@pytest.mark.parametrize('X,Y,match', [
    (np.ones(5), np.ones((5, 2)), 'Expected 2D array X'),
    (np.zeros((0, 2)), np.zeros((0, 2)), 'empty'),
    (np.array([[0.0, 1.0]]), np.array([[1.0, 2.0]]), 'at least 2'),
    (np.column_stack([np.arange(5.0), np.ones(5)]), np.ones((5, 2)), 'constant input column'),
    (np.array([[0.0, 1.0], [np.nan, 2.0], [2.0, 0.0]]), np.ones((3, 2)), 'non-finite'),
    (X3, np.array([[1.0, np.inf], [1, 2], [3, 4]]), 'infinite'),
    (X3, np.ones((3, 3)), 'shape'),
    (X3, np.array([[np.nan, 1], [np.nan, 2], [np.nan, 3]]), 'all NaN'),
])
def test_bad_training_data_raises(X, Y, match):
    with pytest.raises(ValueError, match=match):
        MOGP().fit(X, Y)


def test_bad_params_and_queries_raise():
    rng = np.random.default_rng(14)
    X, Y = heterotopic(rng, 20, 2, 3)
    p = random_params(rng, 2, 3)
    with pytest.raises(ValueError, match="params\\['L'\\] must have shape"):
        MOGP().fit(X, Y, params=dict(p, L=np.ones((2, 2))), optimize=False)
    with pytest.raises(ValueError, match='missing'):
        MOGP().fit(X, Y, params={'v': p['v']}, optimize=False)
    with pytest.raises(ValueError, match='must be positive'):
        MOGP().fit(X, Y, params=dict(p, noise=np.array([0.1, 0.0])), optimize=False)
    with pytest.raises(ValueError, match='must be zero'):
        MOGP(coupled=False).fit(X, Y, params=p, optimize=False)
    with pytest.raises(ValueError, match='not fitted'):
        MOGP().predict(X)
    model = MOGP().fit(X, Y, params=p, optimize=False)
    with pytest.raises(ValueError, match='3 columns'):
        model.predict(np.ones((4, 2)))
    with pytest.raises(ValueError, match='non-finite'):
        model.predict(np.full((1, 3), np.nan))
    with pytest.raises(ValueError, match='shape'):
        model.add(X[:2], Y[:2, :1])


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(15)
    X, Y = heterotopic(rng, 30, 2, 3)
    model = MOGP(noise_floor=0.01, restarts=0, length_floor=0.3, amplitude_floor=0.1,
                 length_ceiling=[np.inf, np.inf, 2.0]).fit(X[:25], Y[:25]).add(X[25:], Y[25:])
    path = tmp_path / 'model.npz'
    model.save(path)
    loaded = MOGP.load(path)
    Xs = rng.uniform(-2, 2, (10, 3))
    for a, b in zip(model.predict(Xs, full_cov=True), loaded.predict(Xs, full_cov=True), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    assert loaded.noise_floor is not None and loaded.coupled and loaded.restarts == 0
    np.testing.assert_array_equal(loaded.length_floor, [0.3, 0.3, 0.3])
    np.testing.assert_array_equal(loaded.length_floor_, model.length_floor_)
    assert loaded.amplitude_floor == 0.1
    np.testing.assert_array_equal(loaded.length_ceiling, [np.inf, np.inf, 2.0])
    assert np.isclose(loaded.log_marginal_likelihood(), model.log_marginal_likelihood())
    loaded.fit(loaded.X_, loaded.Y_)   # still a working model


def test_load_reads_files_written_before_length_floor(tmp_path):
    rng = np.random.default_rng(24)
    X, Y = heterotopic(rng, 20, 2, 3)
    model = MOGP(restarts=0).fit(X, Y)
    model.save(tmp_path / 'new.npz')
    with np.load(tmp_path / 'new.npz') as f:
        old = {k: f[k] for k in f.files if k not in ('length_floor', 'statelength_floor_', 'amplitude_floor',
                                                  'length_ceiling')}
    np.savez(tmp_path / 'old.npz', **old)
    loaded = MOGP.load(tmp_path / 'old.npz')
    assert loaded.length_floor is None and loaded.amplitude_floor is None and loaded.length_ceiling is None
    np.testing.assert_allclose(loaded.length_floor_, model.length_floor_)
    np.testing.assert_allclose(loaded.predict(X)[0], model.predict(X)[0], atol=1e-10)


def test_load_rejects_corrupt_and_foreign_files(tmp_path):
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a zip file at all')
    with pytest.raises(ValueError, match='not a readable MOGP file'):
        MOGP.load(bad)
    foreign = tmp_path / 'foreign.npz'
    np.savez(foreign, a=np.arange(3))
    with pytest.raises(ValueError, match='not a MOGP file'):
        MOGP.load(foreign)
    rng = np.random.default_rng(16)
    X, Y = heterotopic(rng, 10, 2, 2)
    good = tmp_path / 'good.npz'
    MOGP().fit(X, Y, params=random_params(rng, 2, 2), optimize=False).save(good)
    with np.load(good) as f:
        data = {k: f[k] for k in f.files if k != 'param_L'}
    damaged = tmp_path / 'damaged.npz'
    np.savez(damaged, **data)
    with pytest.raises(ValueError, match='damaged'):
        MOGP.load(damaged)
