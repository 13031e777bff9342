"""DynamicsModel on a paper-preset heave step written here (not blimp_sim, built concurrently)."""
import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from blimp_learning.gp import DynamicsModel, LinearMean

DT = 0.2


def heave_rhs(s, a):
    """m = 1 kg: ḧ = F/m, F = 10 a − 0.5 |ḣ| ḣ − 0.05 ḣ (no lift)."""
    hd = s[..., 1]
    return np.stack([hd, 10.0 * a - 0.5 * np.abs(hd) * hd - 0.05 * hd], axis=-1)


def heave_step(s, a):
    k1 = heave_rhs(s, a)
    k2 = heave_rhs(s + 0.5 * DT * k1, a)
    k3 = heave_rhs(s + 0.5 * DT * k2, a)
    k4 = heave_rhs(s + DT * k3, a)
    return s + DT / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def box(rng, n):
    S = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-1, 1, n)])
    return S, rng.uniform(-1, 1, n)


def test_rmse_within_ten_percent_of_independent_sklearn_gps():
    # Next-state targets (the paper's). With delta targets at this seed h' is 44% worse than
    # sklearn's (ḣ' 20% better): sklearn reaches a near-linear ridge (large amplitude and
    # length scales) with a higher likelihood that none of our starts reach. Open issue.
    rng = np.random.default_rng(0)
    S, A = box(rng, 100)
    S_next = heave_step(S, A) + 0.01 * rng.normal(size=S.shape)
    St, At = box(rng, 500)
    truth = heave_step(St, At)
    model = DynamicsModel(output='next', noise_floor=0.005).fit(S, A, S_next)
    rmse = np.sqrt(np.mean((model.predict(St, At)[0] - truth) ** 2, axis=0))
    X, Xt = np.column_stack([S, A]), np.column_stack([St, At])
    offset = S if model.output == 'delta' else 0.0
    sk = []
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', ConvergenceWarning)
        for i in range(2):
            gp = GaussianProcessRegressor(C() * RBF(np.ones(3)) + WhiteKernel(), normalize_y=True,
                                          n_restarts_optimizer=2, random_state=0)
            sk.append(gp.fit(X, (S_next - offset)[:, i]).predict(Xt))
    sk_pred = np.column_stack(sk) + (St if model.output == 'delta' else 0.0)
    sk_rmse = np.sqrt(np.mean((sk_pred - truth) ** 2, axis=0))
    assert np.all(rmse <= 1.1 * sk_rmse), (rmse, sk_rmse)


@pytest.mark.parametrize('target', ['next', 'delta'])
def test_linearize_matches_finite_differences(target):
    rng = np.random.default_rng(1)
    S, A = box(rng, 60)
    model = DynamicsModel(output=target, restarts=0, noise_floor=0.005).fit(S, A, heave_step(S, A))
    s, a = np.array([0.5, -0.2]), np.array([0.3])
    Jac_A, Jac_B, f = model.linearize(s, a)
    np.testing.assert_allclose(f, model.predict(s, a)[0], atol=1e-12)
    # The fitted model is smooth and near-linear (large amplitude, long length scales, large α):
    # the mean carries ~1e-9 rounding noise, so a wide central difference (and a 3e-6 tolerance
    # for its truncation error) is used; test_gp_mogp checks 1e-6 on a well-conditioned model.
    h = 1e-3
    fd_A = np.column_stack([(model.predict(s + h * e, a)[0] - model.predict(s - h * e, a)[0]) / (2 * h)
                            for e in np.eye(2)])
    fd_B = (model.predict(s, a + h)[0] - model.predict(s, a - h)[0]) / (2 * h)
    np.testing.assert_allclose(Jac_A, fd_A, atol=3e-6)
    np.testing.assert_allclose(Jac_B[:, 0], fd_B, atol=3e-6)
    # The true heave step: ∂h'/∂h = 1 and ∂h'/∂a ≈ 10·dt²/2.
    assert abs(Jac_A[0, 0] - 1.0) < 0.05 and abs(Jac_B[0, 0] - 0.2) < 0.05


def test_add_and_shapes():
    rng = np.random.default_rng(2)
    S, A = box(rng, 40)
    S_next = heave_step(S, A)
    model = DynamicsModel(restarts=0).fit(S[:30], A[:30], S_next[:30])
    model.add(S[30:], A[30:], S_next[30:])
    ref = DynamicsModel(restarts=0).fit(S[:30], A[:30], S_next[:30])
    ref.fit(S, A, S_next, params=model.gp.params, optimize=False)
    mean, var = model.predict(S[:5], A[:5])
    assert mean.shape == (5, 2) and var.shape == (5, 2)
    np.testing.assert_allclose(mean, ref.predict(S[:5], A[:5])[0], atol=1e-8)
    m1, v1 = model.predict(S[0], A[:1])
    assert m1.shape == (2,) and v1.shape == (2,)
    assert model.predict(S[:3], A[:3], full_cov=True)[1].shape == (3, 2, 2)
    with pytest.raises(ValueError, match='output'):
        DynamicsModel(output='velocity')
    with pytest.raises(ValueError, match='S_next'):
        model.add(S[:2], A[:2], S_next[:3])
    with pytest.raises(ValueError, match='A must have shape'):
        model.predict(S[:2], A[:3])


def test_linear_mean_is_added_to_the_residual_and_its_jacobian_to_linearize():
    rng = np.random.default_rng(3)
    S, A = box(rng, 40)
    S_next = heave_step(S, A)
    A0, B0 = np.array([[1.0, DT], [0.0, 1.0]]), np.array([[0.5 * 10 * DT ** 2], [10 * DT]])
    model = DynamicsModel(output='next', mean=LinearMean(A0, B0), restarts=0).fit(S, A, S_next)
    # The GP holds the residual s' − (A0 s + B0 a), nothing else.
    residual = DynamicsModel(output='next', restarts=0)
    residual.fit(S, A, S_next - (S @ A0.T + A[:, None] @ B0.T), params=model.gp.params, optimize=False)
    s, a = np.array([0.5, -0.2]), np.array([0.3])
    nominal = A0 @ s + B0 @ a
    np.testing.assert_allclose(model.predict(s, a)[0], residual.predict(s, a)[0] + nominal, atol=1e-10)
    # gp_weight 0 on an output: its mean and derivatives are the nominal model's, the variance the GP's.
    model.gp_weight = np.array([0.0, 1.0])
    Jac_A, Jac_B, f = model.linearize(s, a)
    np.testing.assert_allclose(Jac_A[0], A0[0])
    np.testing.assert_allclose(Jac_B[0], B0[0])
    assert f[0] == pytest.approx(nominal[0])
    np.testing.assert_allclose(model.predict(s, a)[1], residual.predict(s, a)[1], atol=1e-10)
    np.testing.assert_allclose(model.gp_mean(s, a), residual.predict(s, a)[0] + nominal, atol=1e-10)
    # gp_mix: output 0 takes half of each residual; the mean, f and derivatives follow it
    model.gp_weight, model.gp_mix = np.array([0.8, 1.0]), np.array([[0.5, 0.5], [0.0, 1.0]])
    g = residual.predict(s, a)[0]
    expected = nominal + np.array([0.8 * 0.5 * (g[0] + g[1]), g[1]])
    np.testing.assert_allclose(model.predict(s, a)[0], expected, atol=1e-10)
    Jac_A, Jac_B, f = model.linearize(s, a)
    np.testing.assert_allclose(f, expected, atol=1e-10)
    eps = 1e-6
    for j in range(2):
        ds = np.eye(2)[j] * eps
        fd = (model.predict(s + ds, a)[0] - model.predict(s - ds, a)[0]) / (2 * eps)
        np.testing.assert_allclose(Jac_A[:, j], fd, atol=1e-6)
    fd = (model.predict(s, a + eps)[0] - model.predict(s, a - eps)[0]) / (2 * eps)
    np.testing.assert_allclose(Jac_B[:, 0], fd, atol=1e-6)
    np.testing.assert_allclose(model.gp_mean(s, a), g + nominal, atol=1e-10)   # its own, whatever the mix
    with pytest.raises(ValueError, match='mean maps 2 states and 1 actions'):
        DynamicsModel(n_state=3, mean=LinearMean(A0, B0))


def test_delta_output_is_next_output_with_identity_mean():
    rng = np.random.default_rng(4)
    S, A = box(rng, 30)
    S_next = heave_step(S, A)
    delta = DynamicsModel(output='delta', restarts=0).fit(S, A, S_next)
    nominal = DynamicsModel(output='next', mean=LinearMean(np.eye(2), np.zeros((2, 1))))
    nominal.fit(S, A, S_next, params=delta.gp.params, optimize=False)
    s, a = np.array([-0.3, 0.4]), np.array([-0.6])
    for got, want in zip(nominal.linearize(s, a), delta.linearize(s, a), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-10)


def test_a_prediction_asked_again_is_the_same_and_every_change_of_the_gp_renews_it():
    # The viability test asks the GP twice at the same inputs (published and full-residual mean):
    # the second is the first's memo, until the posterior changes.
    rng = np.random.default_rng(3)
    S, A = box(rng, 40)
    S_next = heave_step(S, A)
    model = DynamicsModel(restarts=0).fit(S[:20], A[:20], S_next[:20])
    Sq, Aq = S[:6] + 0.1, A[:6]
    X = np.column_stack([Sq, Aq])

    def fresh():
        return model.gp.predict(X)
    mean, var = model.predict(Sq, Aq)
    var[:] = -1.0                                            # a caller's write is not the memo's
    np.testing.assert_array_equal(model.predict(Sq, Aq)[1], fresh()[1])
    np.testing.assert_array_equal(model.gp_mean(Sq, Aq), model._offset(X) + fresh()[0])
    before = fresh()[1]
    for change in (lambda: model.add(S[20:25], A[20:25], S_next[20:25]),
                   lambda: model.condition(S[:30], A[:30], S_next[:30], inducing=X[:4]),
                   lambda: model.forget(S[:2], A[:2], S_next[:2]),
                   lambda: model.set_inducing(X[1:5], S[2:30], A[2:30], S_next[2:30]),
                   lambda: model.fit(S, A, S_next)):
        change()
        _, var = model.predict(Sq, Aq)
        np.testing.assert_array_equal(var, fresh()[1])
        assert not np.array_equal(var, before)
        before = var
