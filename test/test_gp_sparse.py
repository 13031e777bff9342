"""The sparse (DTC) posterior against the exact one and against its own batch rebuild."""
import numpy as np
import pytest

from blimp_learning.gp import MOGP
from blimp_learning.gp import sparse as sparse_mod

PARAMS = {'v': np.array([0.8, 0.6]), 'L': np.array([[0.7, 0.9, 1.1], [0.8, 0.6, 1.0]]),
          'w': np.array([0.5, 0.4]), 'M': np.array([[0.5, 0.8, 0.9], [0.6, 0.7, 0.5]]),
          'noise': np.array([0.1, 0.05])}


def data(n, seed=0, missing=False):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 3))
    Y = np.c_[np.sin(2 * X[:, 0]) + X[:, 2], np.cos(X[:, 1]) * X[:, 2]] + 0.05 * rng.standard_normal((n, 2))
    if missing:
        Y[rng.random(n) < 0.3, 1] = np.nan   # heterotopic: output 1 unobserved at some rows
    return X, Y


def fixed(X, Y):
    """A MOGP with PARAMS (data units, no standardisation) conditioned exactly on X, Y."""
    return MOGP(2, normalize=False).fit(X, Y, params=PARAMS, optimize=False)


@pytest.fixture
def exact_jitter(monkeypatch):
    monkeypatch.setattr(sparse_mod, 'JITTER', 1e-12)


@pytest.mark.parametrize('missing', [False, True])
def test_sparse_equals_exact_when_every_input_is_inducing(missing, exact_jitter):
    X, Y = data(40, missing=missing)
    Xs = np.random.default_rng(1).uniform(-1.2, 1.2, (30, 3))
    exact = fixed(X, Y)
    sparse = fixed(X, Y).condition_sparse(X, X, Y)
    assert sparse.is_sparse and not exact.is_sparse
    me, ve = exact.predict(Xs)
    ms, vs = sparse.predict(Xs)
    np.testing.assert_allclose(ms, me, atol=1e-8)
    np.testing.assert_allclose(vs, ve, atol=1e-8)
    full_s, full_e = sparse.predict(Xs, full_cov=True)[1], exact.predict(Xs, full_cov=True)[1]
    np.testing.assert_allclose(full_s, full_e, atol=1e-8)
    cross_s, cross_e = sparse.posterior_cov(Xs[:5], Xs[5:9]), exact.posterior_cov(Xs[:5], Xs[5:9])
    np.testing.assert_allclose(cross_s, cross_e, atol=1e-8)
    np.testing.assert_allclose(sparse.jacobian(Xs[:4]), exact.jacobian(Xs[:4]), atol=1e-7)


def test_default_jitter_keeps_sparse_within_its_size_of_exact():
    X, Y = data(40)
    Xs = np.random.default_rng(1).uniform(-1, 1, (30, 3))
    me, ve = fixed(X, Y).predict(Xs)
    ms, vs = fixed(X, Y).condition_sparse(X, X, Y).predict(Xs)
    assert np.max(np.abs(ms - me)) < 1e-3 and np.max(np.abs(vs - ve)) < 1e-3


def test_fewer_inducing_inputs_approximate_the_exact_posterior():
    X, Y = data(300)
    Xs = np.random.default_rng(2).uniform(-1, 1, (200, 3))
    me, _ = fixed(X, Y).predict(Xs)
    ms, vs = fixed(X, Y).condition_sparse(X[:60], X, Y).predict(Xs)
    assert np.sqrt(np.mean((ms - me) ** 2)) < 0.05 * np.std(me)
    assert np.all(vs >= 0)


@pytest.mark.parametrize('missing', [False, True])
def test_incremental_add_equals_the_batch_rebuild(missing):
    X, Y = data(120, missing=missing)
    Xs = np.random.default_rng(3).uniform(-1, 1, (50, 3))
    inc = fixed(X, Y).condition_sparse(X[:30], X[:50], Y[:50])
    for k in range(50, 120, 7):
        inc.add(X[k:k + 7], Y[k:k + 7])
    batch = fixed(X, Y).condition_sparse(X[:30], X, Y)
    np.testing.assert_allclose(inc.predict(Xs)[0], batch.predict(Xs)[0], atol=1e-9)
    np.testing.assert_allclose(inc.predict(Xs)[1], batch.predict(Xs)[1], atol=1e-9)
    assert inc.sparse_.n_obs == batch.sparse_.n_obs


def test_forgetting_rows_equals_rebuilding_without_them():
    X, Y = data(120)
    Xs = np.random.default_rng(4).uniform(-1, 1, (50, 3))
    model = fixed(X, Y).condition_sparse(X[:30], X, Y).forget(X[:40], Y[:40])
    rebuilt = fixed(X, Y).condition_sparse(X[:30], X[40:], Y[40:])
    np.testing.assert_allclose(model.predict(Xs)[0], rebuilt.predict(Xs)[0], atol=1e-8)
    np.testing.assert_allclose(model.predict(Xs)[1], rebuilt.predict(Xs)[1], atol=1e-9)


def test_replacing_an_inducing_input_equals_rebuilding_with_the_new_set():
    X, Y = data(120)
    Xs = np.random.default_rng(5).uniform(-1, 1, (50, 3))
    Z = X[:30].copy()
    model = fixed(X, Y).condition_sparse(Z, X, Y)
    Z2 = np.vstack([np.delete(Z, 7, axis=0), X[100:103]])   # one member out, three new
    model.set_inducing(Z2, X, Y)
    rebuilt = fixed(X, Y).condition_sparse(Z2, X, Y)
    np.testing.assert_allclose(model.inducing_inputs, Z2)
    np.testing.assert_allclose(model.predict(Xs)[0], rebuilt.predict(Xs)[0], atol=1e-9)
    np.testing.assert_allclose(model.predict(Xs)[1], rebuilt.predict(Xs)[1], atol=1e-9)
    np.testing.assert_allclose(model.jacobian(Xs[:3]), rebuilt.jacobian(Xs[:3]), atol=1e-8)


def test_sparse_jacobian_matches_finite_differences():
    X, Y = data(150)
    model = fixed(X, Y).condition_sparse(X[:40], X, Y)
    x = np.array([0.1, -0.3, 0.4])
    J = model.jacobian(x)
    h = 1e-6
    fd = np.stack([(model.predict((x + h * e)[None])[0][0] - model.predict((x - h * e)[None])[0][0]) / (2 * h)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-6)


def test_sparse_model_survives_save_and_load(tmp_path):
    X, Y = data(120)
    Xs = np.random.default_rng(6).uniform(-1, 1, (20, 3))
    model = MOGP(2, restarts=0).fit(X[:40], Y[:40]).condition_sparse(X[:40], X, Y)
    model.save(tmp_path / 'm.npz')
    back = MOGP.load(tmp_path / 'm.npz')
    assert back.is_sparse and back.sparse_.n_obs == model.sparse_.n_obs
    np.testing.assert_allclose(back.predict(Xs)[0], model.predict(Xs)[0], rtol=1e-12)
    np.testing.assert_allclose(back.predict(Xs)[1], model.predict(Xs)[1], rtol=1e-10)


def test_sparse_calls_on_an_exact_model_say_what_to_do():
    X, Y = data(20)
    with pytest.raises(ValueError, match='condition_sparse'):
        fixed(X, Y).forget(X[:2], Y[:2])


@pytest.mark.parametrize('sparse', [False, True])
@pytest.mark.parametrize('missing', [False, True])
def test_held_out_mean_equals_conditioning_without_the_fold(sparse, missing):
    X, Y = data(90, missing=missing)
    Z = X[::3]
    folds = np.array_split(np.arange(50), 4)   # folds of the newest 50 rows

    def conditioned(keep):
        model = fixed(X[keep], Y[keep])
        return model.condition_sparse(Z, X[keep], Y[keep]) if sparse else model
    held = conditioned(np.arange(90)).held_out_mean(X[40:], Y[40:], folds)
    for f in folds:
        without = conditioned(np.setdiff1d(np.arange(90), 40 + f))
        expected = np.where(np.isfinite(Y[40 + f]), without.predict(X[40 + f])[0], np.nan)
        np.testing.assert_allclose(held[f], expected, atol=1e-7 if sparse else 1e-10)


def test_held_out_mean_of_the_exact_posterior_refuses_rows_it_does_not_hold():
    X, Y = data(40)
    with pytest.raises(ValueError, match='newest rows'):
        fixed(X, Y).held_out_mean(X[:20], Y[:20], [np.arange(20)])


@pytest.mark.parametrize('sparse', [False, True])
def test_one_outputs_variance_is_predicts(sparse):
    X, Y = data(80, missing=True)
    gp = fixed(X, Y)
    if sparse:
        gp.condition_sparse(X[::4], X, Y)
    Xs = np.random.default_rng(5).uniform(-3, 3, (300, X.shape[1]))   # more than one PREDICT_BLOCK
    var = gp.predict(Xs)[1]
    for i in range(Y.shape[1]):
        np.testing.assert_allclose(gp.predict_var(Xs, i), var[:, i], rtol=1e-10, atol=1e-14)
