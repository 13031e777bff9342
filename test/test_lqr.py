"""LQR tracker: dlqr gains against an independent Riccati solve, feed-forward, rejection."""
import numpy as np
import pytest
import scipy.linalg

from blimp_learning.control.lqr import LQRTracker, ModelRejected, validate_weights

DT = 0.25


def heave_model(k=0.3, m=1.9, c=0.05):
    """Hover linearisation of the blimp heave model, discretised by forward Euler."""
    A = np.array([[1.0, DT], [0.0, 1.0 - DT * c / m]])
    B = np.array([[0.0], [DT * k / m]])
    return A, B


def test_gain_matches_scipy_riccati():
    A, B = heave_model()
    Q, R = np.diag([10.0, 1.0]), np.array([[0.5]])
    tr = LQRTracker(Q, R, tolerance=[0.05, 0.05])
    law = tr.set_model(A, B, f=np.zeros(2), s_star=np.zeros(2), a_star=np.zeros(1))
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    np.testing.assert_allclose(law.K, K, rtol=1e-8)


def test_target_is_a_fixed_point_of_the_linear_model():
    A, B = heave_model()
    s_star, a_star = np.array([0.5, 0.0]), np.array([0.1])
    f = s_star + np.array([0.0, 0.02])  # the model drifts up at the target with a*
    tr = LQRTracker(np.eye(2), np.eye(1), tolerance=[1e-9, 1e-9])
    law = tr.set_model(A, B, f, s_star, a_star)
    s_next = f + A @ (s_star - s_star) + B @ (law.u_ff - a_star)
    np.testing.assert_allclose(s_next, s_star, atol=1e-12)


def test_closed_loop_reaches_target_and_then_applies_a_star():
    A, B = heave_model()
    s_star, a_star = np.array([0.6, 0.0]), np.array([0.0])
    tr = LQRTracker(np.diag([10.0, 1.0]), np.array([[1.0]]), tolerance=[0.02, 0.02])
    tr.set_model(A, B, f=s_star, s_star=s_star, a_star=a_star)
    s = np.array([-0.5, 0.0])
    reached_at = None
    for k in range(400):
        a, reached = tr.command(s)
        assert -1.0 <= a[0] <= 1.0
        if reached:
            reached_at = k
            np.testing.assert_array_equal(a, a_star)
            break
        s = A @ s + B @ a
    assert reached_at is not None


def test_uncontrollable_and_nonfinite_models_are_rejected():
    tr = LQRTracker(np.eye(2), np.eye(1), tolerance=[0.1, 0.1])
    A = np.eye(2)
    with pytest.raises(ModelRejected, match='controllable'):
        tr.set_model(A, np.zeros((2, 1)), np.zeros(2), np.zeros(2), np.zeros(1))
    assert tr.law is None
    with pytest.raises(ModelRejected, match='non-finite'):
        tr.set_model(np.array([[np.nan, 0], [0, 1]]), np.ones((2, 1)), np.zeros(2), np.zeros(2), [0.0])
    with pytest.raises(ModelRejected, match='shapes'):
        tr.set_model(np.eye(3), np.ones((3, 1)), np.zeros(3), np.zeros(3), [0.0])


@pytest.mark.parametrize('Q,R,match', [
    (np.diag([1.0, -1.0]), np.eye(1), 'Q must be symmetric positive semi-definite'),
    (np.eye(2), np.zeros((1, 1)), 'R must be symmetric positive definite'),
    (np.eye(3), np.eye(1), 'Q must be a finite 2x2'),
])
def test_bad_weights_are_named(Q, R, match):
    with pytest.raises(ValueError, match=match):
        validate_weights(Q, R, 2, 1)
