"""LQR tracker: dlqr gains against an independent Riccati solve, feed-forward, rejection."""
import numpy as np
import pytest
import scipy.linalg

from blimp_learning.control.lqr import LQRTracker, ModelRejected, RunupParams, validate_weights, weight_matrix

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
    (np.eye(3), np.eye(1), 'Q must be a 2x2 matrix, got shape'),
    (np.diag([np.nan, 1.0]), np.eye(1), r'Q must be finite, got \[\[nan, 0.0\], \[0.0, 1.0\]\]'),
])
def test_bad_weights_are_named(Q, R, match):
    with pytest.raises(ValueError, match=match):
        validate_weights(Q, R, 2, 1)


# --- targets at speed: run-up, approach from the correct side, recovery --------------------------

A0 = np.array([[1.0, DT], [0.0, 1.0]])   # the nominal prior model (config/learner.yaml)
B0 = np.array([[0.0], [0.04]])
TOL = [0.05, 0.05]


def nominal_tracker(box_lo=(-1.0, -0.6), **runup):
    """The tracker with the default settings but ``runup``'s RunupParams fields."""
    return LQRTracker(np.diag([10.0, 1.0]), np.eye(1), TOL, runup=RunupParams(**runup), box_lo=box_lo)


def set_nominal(tr, s_star, a_star):
    """The nominal model's own linearisation at x*: f* = A0 s* + B0 a*."""
    s_star, a_star = np.asarray(s_star, float), np.asarray(a_star, float)
    return tr.set_model(A0, B0, A0 @ s_star + B0 @ a_star, s_star, a_star)


def run(tr, step, s, n_steps):
    """Closed loop: (states, commands, step index of the first reached or None)."""
    states, commands, reached_at = [], [], None
    for k in range(n_steps):
        a, reached = tr.command(s)
        commands.append(a[0])
        if reached and reached_at is None:
            reached_at = k
            break
        s = step(s, a)
        states.append(s)
    return np.array(states), np.array(commands), reached_at


def linear_step(s, a):
    return A0 @ s + B0 @ a


@pytest.mark.parametrize('v_star', [-0.56, -0.3, 0.3, 0.56])
def test_runup_point_lies_behind_the_target(v_star):
    tr = nominal_tracker()
    law = set_nominal(tr, [-0.28, v_star], [0.0])
    assert tr.phase == 'runup'
    h_r = law.s_runup[0]
    assert law.s_runup[1] == 0.0
    assert np.sign(-0.28 - h_r) == np.sign(v_star)      # s* is ahead of h_r in the direction of ḣ*
    alpha = 0.04 * 1.0 / DT / tr.params.scale
    expected = -0.28 - np.sign(v_star) * v_star ** 2 / (2 * alpha)
    assert h_r == pytest.approx(np.clip(expected, -1.25, 1.25))


def test_slow_targets_and_runup_off_use_the_plain_law():
    tr = nominal_tracker()
    law = set_nominal(tr, [0.3, 0.05], [0.0])
    assert law.s_runup is None and tr.phase == 'direct'
    plain = nominal_tracker(enabled=False)
    law = set_nominal(plain, [0.3, 0.5], [0.0])
    assert law.s_runup is None
    s = np.array([0.9, 0.2])
    np.testing.assert_allclose(plain.command(s)[0], np.clip(law.u_ff - law.K @ (s - law.s_star), -1, 1))


def symmetric_plant():
    # With the preset's reverse thrust ratio (0.6) the blimp sinks at most 0.51 m/s, so the
    # ḣ* = −0.56 m/s targets below would be out of its reach: these tests are about the tracker.
    # No walls: the run-up point may lie runup.margin beyond the box, and past the ceiling.
    from blimp_sim.heave import BlimpHeave
    return BlimpHeave.realistic(reverse_thrust_ratio=1.0, h_min=-np.inf, h_max=np.inf)


def heave_step(model):
    """The noise-free plant s -> s' under a; it carries the lagged motor thrust from call to call."""
    full = model.full_state(np.zeros(2), 0.0)

    def step(s, a):
        nonlocal full
        full = np.asarray(model.step(np.concatenate([s, full[2:]]), np.asarray(a, float), noise_free=True))
        return full[:2]
    return step


@pytest.mark.parametrize('s_star,a_star,s0', [
    ([-0.28, -0.56], [-0.6], [-0.8, 0.0]),     # the measured failure: below h* but ḣ* < 0
    ([-0.28, -0.56], [-0.6], [-0.8, 0.3]),     # ... and moving up
    ([0.3, 0.45], [0.7], [0.7, -0.2]),         # above h*, ḣ* > 0, moving down
    ([0.5, 0.5], [0.75], [0.8, 0.0]),
])
def test_from_the_wrong_side_the_nominal_model_drives_the_blimp_to_s_star(s_star, a_star, s0):
    # The tracker knows only the nominal linear model (f* = A0 s* + B0 a*); the plant is BlimpHeave.
    step = heave_step(symmetric_plant())
    plain = nominal_tracker(enabled=False)
    set_nominal(plain, s_star, a_star)
    assert run(plain, step, np.array(s0, float), 400)[2] is None       # the problem this solves
    tr = nominal_tracker()
    set_nominal(tr, s_star, a_star)
    states, commands, reached_at = run(tr, step, np.array(s0, float), 400)
    assert reached_at is not None, f'not reached; final state {states[-1]}'
    assert np.all(np.isfinite(commands)) and np.all(np.abs(commands) <= 1.0)
    assert np.all(np.abs(states[:, 0]) <= 1.5)          # within the run-up region


def heave_linearisation(model, s_star, a_star, eps=1e-5):
    """Finite-difference linearisation of the noise-free BlimpHeave step at x*."""
    def f(s, a):   # the motor settled on a (the map a model of x = [s, a] describes)
        return model.transitions(np.concatenate([s, a])[None])[0]
    f0 = f(s_star, a_star)
    A = np.column_stack([(f(s_star + eps * e, a_star) - f0) / eps for e in np.eye(2)])
    B = ((f(s_star, a_star + eps) - f0) / eps).reshape(2, 1)
    return A, B, f0


@pytest.mark.parametrize('s_star,a_star,s0', [
    ([-0.28, -0.56], [-0.6], [-0.8, 0.0]),
    ([0.3, 0.45], [0.7], [0.7, -0.2]),
])
def test_from_the_wrong_side_the_blimp_reaches_s_star_with_its_own_linearisation(s_star, a_star, s0):
    model = symmetric_plant()
    s_star, a_star = np.array(s_star), np.array(a_star)
    tr = nominal_tracker()
    tr.set_model(*heave_linearisation(model, s_star, a_star), s_star, a_star)
    plain = nominal_tracker(enabled=False)
    plain.set_model(*heave_linearisation(model, s_star, a_star), s_star, a_star)
    assert run(plain, heave_step(model), np.array(s0, float), 400)[2] is None
    states, commands, reached_at = run(tr, heave_step(model), np.array(s0, float), 400)
    assert reached_at is not None, f'not reached; final state {states[-1]}'
    assert np.all(np.isfinite(commands)) and np.all(np.abs(commands) <= 1.0)


def test_recovery_engages_far_outside_the_box_and_returns_inside():
    tr = nominal_tracker()
    set_nominal(tr, [-0.28, -0.56], [0.0])
    s = np.array([-2.2, 0.0])
    a, reached = tr.command(s)
    assert tr.phase == 'recover' and not reached and a[0] > 0     # below the box: push up
    for _ in range(200):
        s = linear_step(s, tr.command(s)[0])
        if tr.phase != 'recover':
            break
    assert tr.phase == 'runup'
    assert np.all(np.abs(s) <= [1.0, 0.6])
    tr.command(np.array([0.0, 1.5]))                                 # far too fast
    assert tr.phase == 'recover'


def test_a_republished_target_keeps_its_phase_and_a_new_one_restarts():
    tr = nominal_tracker()
    set_nominal(tr, [-0.28, -0.56], [0.0])
    tr.command(np.array([1.3, 0.0]))                      # behind h* far enough: approach
    assert tr.phase == 'approach'
    set_nominal(tr, [-0.28, -0.56], [0.0])
    assert tr.phase == 'approach'
    set_nominal(tr, [0.2, 0.4], [0.0])
    assert tr.phase == 'runup'


def test_commands_are_finite_and_saturated_everywhere():
    rng = np.random.default_rng(3)
    tr = nominal_tracker()
    for _ in range(200):
        s_star = rng.uniform([-1, -0.6], [1, 0.6])
        A = A0 + rng.normal(0, 0.2, (2, 2))
        B = B0 + rng.normal(0, 0.02, (2, 1))
        try:
            tr.set_model(A, B, s_star + rng.normal(0, 0.3, 2), s_star, rng.uniform(-1, 1, 1))
        except ModelRejected:
            continue
        for s in rng.normal(0, 1, (20, 2)) * rng.choice([1, 10, 1e6], (20, 1)):
            a, _ = tr.command(s)
            assert a.shape == (1,) and np.all(np.isfinite(a)) and -1.0 <= a[0] <= 1.0


@pytest.mark.parametrize('kwargs,match', [
    (dict(box_lo=(1.0, 0.6)), 'box_hi'),
    (dict(scale=0.0), 'runup.scale'),
    (dict(margin=1.0, recover_margin=(0.5, 0.4)), 'runup.recover_margin'),
    (dict(tolerance=(0.1,)), 'runup.tolerance'),
    (dict(hold_limit=-1.0), 'runup.hold_limit'),
    (dict(nominal_authority=float('nan')), 'runup.nominal_authority'),
])
def test_bad_runup_parameters_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        nominal_tracker(**kwargs)


def test_recovery_survives_a_wrong_learned_linearisation():
    # Measured in the closed loop: a learned A with a spurious spring (A21 < 0) and a weak B make
    # dlqr's K_h negative; with that gain a hold above the box climbed to h = 200 m.
    step = heave_step(symmetric_plant())
    tr = nominal_tracker()
    s_star, a_star = np.array([-0.45, 0.29]), np.array([0.64])
    A, B = np.array([[0.89, 0.25], [-0.33, 1.0]]), np.array([[0.0], [0.01]])
    law = tr.set_model(A, B, s_star + np.array([0.07, 0.0]), s_star, a_star)
    assert law.K[0, 0] < 0
    s = np.array([2.3, 0.3])
    for _ in range(200):
        a, _ = tr.command(s)
        assert np.isfinite(a[0]) and abs(a[0]) <= 1.0
        s = step(s, a)
        if tr.phase != 'recover':
            break
    assert np.all(np.abs(s) <= [1.0, 0.6])


def test_weight_matrix_of_a_diagonal_or_a_row_major_parameter():
    np.testing.assert_array_equal(weight_matrix([10, 1], 2, 'Q'), [[10.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(weight_matrix([4.0, 1.0, 1.0, 2.0], 2, 'Q'), [[4.0, 1.0], [1.0, 2.0]])
    np.testing.assert_array_equal(weight_matrix([0.5], 1, 'R'), [[0.5]])
    with pytest.raises(ValueError, match=r'^parameter Q: expected 2 \(diagonal\) or 4 values, got 3$'):
        weight_matrix([1.0, 2.0, 3.0], 2, 'Q')
