"""MPC tracker: feasibility outside the box, LQR agreement, limits and box on the blimp, failures."""
from dataclasses import replace

import control
import numpy as np
import pytest

from blimp_learning.control.linear import lag_share, min_time
from blimp_learning.control.lqr import ModelRejected
from blimp_learning.control.mpc import MPCTracker
from blimp_learning.control.mpc_params import SIM_TIME_LIMIT, MPCParams
from blimp_learning.control.qp import time_summary
from blimp_learning.control.supervisor import Supervisor
from blimp_learning.evaluation.flight import OUTSIDE_MARGIN
from blimp_sim.dynamics import BlimpHeave

DT = 0.25
A0 = np.array([[1.0, DT], [0.0, 1.0]])   # the nominal prior model (config/learner.yaml)
B0 = np.array([[0.0049], [0.04]])
UNTIMED = MPCParams(time_limit=SIM_TIME_LIMIT)   # OSQP's iterations decide, not the machine's load


def random_model(rng):
    """A plausible learned linearisation: A near [[1, dt], [0, 0.97]], B near [[0], [0.04]]."""
    A = np.array([[1.0, DT], [0.0, 0.97]]) + rng.normal(0, [[0.01, 0.01], [0.02, 0.03]])
    B = np.array([[0.0], [0.04]]) + rng.normal(0, [[0.002], [0.008]])
    return A, B


def plant_linearisation(model, s_star, a_star, eps=1e-5):
    """Finite-difference linearisation of the noise-free BlimpHeave at x*, the motor settled on a*."""
    def f(s, a):
        return model.transitions(np.concatenate([s, a])[None], noise_free=True)[0]
    s_star, a_star = np.asarray(s_star, float), np.asarray(a_star, float)
    f0 = f(s_star, a_star)
    A = np.column_stack([(f(s_star + eps * e, a_star) - f0) / eps for e in np.eye(2)])
    return A, ((f(s_star, a_star + eps) - f0) / eps).reshape(2, 1), f0


def fly(tracker, s0, a0, s_star, a_star, periods, rng=None, republish=10):
    """Closed loop on BlimpHeave.realistic, the target re-published (re-linearised) every ``republish``."""
    model = BlimpHeave.realistic()
    full = model.full_state(np.asarray(s0, float), a0)
    states, commands = [], []
    for k in range(periods):
        if k % republish == 0:
            tracker.set_model(*plant_linearisation(model, s_star, a_star), s_star, a_star)
        a, _ = tracker.command(full[:2])
        commands.append(a[0])
        full = model.step(full, a, rng=rng, noise_free=rng is None)
        states.append(full[:2])
    return np.array(states), np.array(commands)


# --- 1. never infeasible ----------------------------------------------------------------------------

@pytest.mark.parametrize('envelope', [False, True])
@pytest.mark.parametrize('horizon', [16, MPCParams().horizon])
def test_states_outside_the_box_never_make_the_qp_infeasible(envelope, horizon):
    rng = np.random.default_rng(0)
    tr = MPCTracker(replace(UNTIMED, horizon=horizon))
    solves = 0
    for _ in range(20):   # 240 cold solves (40 models, 480 solves, passed the same asserts at twice the time)
        A, B = random_model(rng)
        s_star = rng.uniform([-0.9, -0.5], [0.9, 0.5])
        a_star = rng.uniform(-1, 1, 1)
        f = s_star + rng.normal(0, 0.02, 2)
        ends = [f + B[:, 0] * (end - a_star[0]) * rng.uniform(0.5, 1.0) for end in (-1.0, 1.0)]
        braking = rng.uniform(0.02, 0.3, 2)   # the stopping envelope's rows, on states far outside it
        tr.set_model(A, B, f, s_star, a_star, *((ends, braking) if envelope else (None, None)))
        states = [[2.0, 1.0], [-2.0, -1.0]] + rng.uniform([-3, -2], [3, 2], (10, 2)).tolist()
        for s in states:
            a, reached = tr.command(s)
            solves += 1
            assert not reached and a.shape == (1,) and -1.0 <= a[0] <= 1.0
    assert not any('infeasible' in k for k in tr.counts), tr.counts
    # Cold starts far outside (3 m, 2 m/s; a new random model every 12 states) can take OSQP to its
    # limits, the more the longer the horizon; each such solve is counted and gave the last plan
    # or the safe command. In flight, warm-started, the default horizon takes ~60 iterations.
    failed = solves - tr.counts['solved']
    assert tr.counts['reused_plan'] + tr.counts['safe_command'] == failed, tr.counts
    if not envelope:     # with it, states 2 m/s past its rows: 43 % of these cold solves at 40 steps
        assert failed == 0 if horizon == 16 else failed < 0.2 * solves, tr.counts


# --- 2. the LQR law when no constraint is active ----------------------------------------------------

@pytest.mark.parametrize('horizon,offset', [(4, 0.0), (4, 0.2), (40, 0.0)])
def test_unconstrained_first_action_is_the_lqr_law(horizon, offset):
    # Terminal cost = the discrete Riccati solution: with no motor lag the plan's first action is the
    # infinite-horizon LQR's for any horizon (with Q as terminal cost, N = 4 is off by 0.44).
    # f* = s* + B·offset puts the hold command at a* − offset.
    A, B = np.array([[1.0, DT], [0.0, 0.97]]), np.array([[0.0049], [0.04]])
    Q, R = np.diag([10.0, 1.0]), np.array([[1.0]])
    params = replace(UNTIMED, horizon=horizon, R_delta=0.0, motor_lag=0.0, eps_abs=1e-9, eps_rel=1e-9)
    tr = MPCTracker(params, box_lo=(-10, -10), box_hi=(10, 10))
    s_star, a_star = np.array([0.1, 0.0]), np.array([0.05])
    tr.set_model(A, B, s_star + B[:, 0] * offset, s_star, a_star)
    K = control.dlqr(A, B, Q, R)[0]
    for s in ([0.2, 0.05], [0.0, -0.1], [0.3, 0.0]):
        a, _ = tr.command(s)
        expected = a_star - offset - K @ (np.array(s) - s_star)
        assert abs(expected[0]) < 1.0                                 # the limits are not active
        np.testing.assert_allclose(a, expected, atol=1e-4)


def test_with_a_previous_command_the_change_is_penalised():
    tr = MPCTracker(replace(UNTIMED, R_delta=0.0))
    tr.set_model(A0, B0, np.zeros(2), np.zeros(2), [0.0])
    a_free = tr.command([0.3, 0.0], a_prev=0.5)[0][0]
    tr = MPCTracker(replace(UNTIMED, R_delta=5.0))
    tr.set_model(A0, B0, np.zeros(2), np.zeros(2), [0.0])
    a_smooth = tr.command([0.3, 0.0], a_prev=0.5)[0][0]
    assert a_free < a_smooth < 0.5


# --- 3. action limits and the soft box on the blimp -------------------------------------------------

def test_from_fast_upward_near_the_top_it_brakes_at_once_with_full_authority():
    # From h = 0.9 m at 0.5 m/s upward no command stops the blimp below 1.1 m: a = −1 throughout
    # stops it at 1.98 m (weak reverse thrust, lift). The MPC must do just that, then come back.
    model = BlimpHeave.realistic()
    full, h_bound = model.full_state(np.array([0.9, 0.5]), 0.5), 0.9
    while full[1] > 0:
        full = model.step(full, np.array([-1.0]), noise_free=True)
        h_bound = max(h_bound, full[0])
    for s_star, a_star in (([0.5, 0.0], [-0.11]), ([0.95, 0.55], [0.75])):
        states, commands = fly(MPCTracker(UNTIMED), [0.9, 0.5], 0.5, s_star, a_star, 80)
        stop = int(np.argmax(states[:, 1] <= 0))                    # the first period at rest
        np.testing.assert_allclose(commands[:stop + 1], -1.0, atol=5e-3)    # OSQP eps 1e-3
        assert states[:, 0].max() == pytest.approx(h_bound, abs=1e-3)
        assert np.all(np.abs(commands) <= 1.0)
        assert abs(states[-1, 0]) <= 1.0 + OUTSIDE_MARGIN             # back inside the box (soft)


@pytest.mark.parametrize('s0', [[0.0, 0.0], [0.5, 0.0], [-0.8, 0.3], [0.8, 0.2]])
def test_an_edge_target_at_full_speed_never_takes_the_blimp_past_the_wall(s0):
    # h* = 0.95 m at 0.55 m/s upward cannot be reached without coasting to ≈ 2 m: the soft box
    # keeps the blimp below the wall at 1.1 m while the target is asked for 50 s.
    states, commands = fly(MPCTracker(UNTIMED), s0, 0.0, [0.95, 0.55], [0.75], 200,
                           rng=np.random.default_rng(0))
    assert states[:, 0].max() <= 1.1
    assert np.all(np.abs(commands) <= 1.0)


@pytest.mark.parametrize('s_star,a_star,s0', [
    ([0.0, 0.3], [0.3], [-0.6, 0.0]),
    ([0.3, 0.3], [0.6], [0.5, 0.0]),      # from the wrong side: the plan runs up from below
    ([0.0, -0.3], [-0.5], [0.6, 0.0]),
])
def test_arrival_plans_the_run_up_and_reaches_a_target_at_speed(s_star, a_star, s0):
    tr = MPCTracker(UNTIMED)
    model = BlimpHeave.realistic()
    tr.set_model(*plant_linearisation(model, s_star, a_star), s_star, a_star)
    full = model.full_state(np.array(s0), 0.0)
    for _ in range(60):
        a, reached = tr.command(full[:2])
        if reached:
            break
        full = model.step(full, a, noise_free=True)
    assert reached, f'not reached; final state {full[:2]}'
    np.testing.assert_array_equal(a, a_star)
    assert tr.phase == 'arrival' and tr.counts['solved'] > 0


def test_at_the_target_it_applies_a_star():
    tr = MPCTracker(UNTIMED)
    tr.set_model(A0, B0, A0 @ [0.2, 0.0] + B0[:, 0] * 0.1, [0.2, 0.0], [0.1])
    assert tr.reached([0.23, 0.04]) and not tr.reached([0.26, 0.0])
    a, reached = tr.command([0.23, 0.04])
    assert reached and a[0] == 0.1


# --- 3b. the action's ends and the stopping envelope --------------------------------------------------

def asymmetric(s, a):
    """A blimp whose reverse thrust is 0.6 of its forward thrust (realistic preset's constants, no lag)."""
    h, v = s
    acc = ((0.3 if a >= 0 else 0.18) * a + 0.02 - 0.05 * v - 0.51 * abs(v) * v) / 1.905
    return np.array([h + v * DT + 0.5 * acc * DT ** 2, v + acc * DT])


def published(s_star, a_star, eps=1e-6):
    """The learner's publication for ``asymmetric`` at x*: [A | B | f*], the action's ends, the braking."""
    s_star, f0 = np.asarray(s_star, float), asymmetric(s_star, a_star)
    A = np.column_stack([(asymmetric(s_star + eps * e, a_star) - f0) / eps for e in np.eye(2)])
    B = ((asymmetric(s_star, a_star + eps) - f0) / eps).reshape(2, 1)
    ends = np.array([asymmetric(s_star, -1.0), asymmetric(s_star, 1.0)])
    braking = [-asymmetric([1.0, 0.0], -1.0)[1] / DT, asymmetric([-1.0, 0.0], 1.0)[1] / DT]
    return A, B, f0, ends, braking


def highest(tracker, s0, periods=120):
    s, top = np.asarray(s0, float), -np.inf
    for _ in range(periods):
        a, _ = tracker.command(s)
        s = asymmetric(s, a[0])
        top = max(top, s[0])
    return top


@pytest.mark.parametrize('s_star,a_star', [([0.6, 0.25], 0.9), ([0.7, 0.2], 0.8), ([0.4, 0.35], 0.95)])
def test_with_the_action_ends_it_stops_inside_the_box_where_the_tangent_overshoots(s_star, a_star):
    # The tangent at a* > 0 promises the forward thrust's slope for braking too; the reverse
    # thrust gives 0.6 of it. Targets near the ceiling at speed, approached fast from below.
    tops = {}
    for name in ('tangent', 'ends'):
        for s0 in ([0.2, 0.35], [0.0, 0.45], [0.5, 0.3]):
            A, B, f, ends, braking = published(s_star, a_star)
            tr = MPCTracker(UNTIMED)
            tr.set_model(A, B, f, s_star, [a_star], *((ends, braking) if name == 'ends' else (None, None)))
            tops.setdefault(name, []).append(highest(tr, s0))
    assert max(tops['ends']) <= 1.01                # the box's 1 m, within OSQP's tolerance
    assert max(tops['tangent']) > 1.05              # without them, past the 5 cm the flight figures count


def lagged(tau: float, substeps: int = 50):
    """``asymmetric``'s blimp with a first-order motor lag τ, integrated in sub-steps: x = [h, v, u]."""
    def step(x, a):
        h, v, u = x
        d = DT / substeps
        for _ in range(substeps):
            acc = ((0.3 if u >= 0 else 0.18) * u + 0.02 - 0.05 * v - 0.51 * abs(v) * v) / 1.905
            h, v, u = h + v * d, v + acc * d, u + (a - u) * d / tau
        return np.array([h, v, u])
    return step


@pytest.mark.parametrize('s_star,a_star,s0', [([0.6, 0.25], 0.9, [0.3, 0.25]), ([0.7, 0.2], 0.8, [0.2, 0.35]),
                                              ([0.7, 0.2], 0.8, [0.3, 0.25]), ([0.5, 0.2], 0.9, [0.2, 0.35])])
def test_a_plan_that_allows_for_the_motor_lag_stops_inside_the_box_where_a_lag_free_one_overshoots(
        s_star, a_star, s0):
    # Approached at full thrust (u = 1): braking comes late by the lag (τ 0.2 s, the held-out blimp's).
    step, tops = lagged(0.2), {}
    A, B, f, ends, braking = published(s_star, a_star)
    for motor_lag in (0.0, 0.2):
        tr = MPCTracker(replace(UNTIMED, motor_lag=motor_lag))
        tr.set_model(A, B, f, s_star, [a_star], ends, braking)
        x, tops[motor_lag] = np.array([*s0, 1.0]), -np.inf
        for _ in range(120):
            x = step(x, tr.command(x[:2])[0][0])
            tops[motor_lag] = max(tops[motor_lag], x[0])
    assert tops[0.2] <= 1.0
    assert tops[0.0] > 1.01                          # past the box by more than OSQP's tolerance


def test_lag_share_is_the_mean_thrust_a_first_order_lag_holds_back():
    for tau in (0.05, 0.1, 0.2, 0.25, 1.0):
        u, mean, n = 0.0, 0.0, 20000                   # a step of the command from 0 to 1 at t = 0
        for _ in range(n):
            mean += u / n
            u += (1.0 - u) * (DT / n) / tau
        assert lag_share(tau, DT) == pytest.approx(1.0 - mean, abs=1e-3)
    assert lag_share(0.0, DT) == 0.0


def test_a_star_is_withheld_where_it_would_leave_the_stopping_envelope():
    s_star, a_star = [0.75, 0.2], 0.95              # reached, a* carries the blimp on at ~0.24 m/s
    A, B, f, ends, braking = published(s_star, a_star)
    tr = MPCTracker(UNTIMED)
    tr.set_model(A, B, f, s_star, [a_star], ends, braking)
    a, reached = tr.command([0.76, 0.22])
    assert not reached and a[0] < a_star and tr.counts['a_star_withheld'] == 1
    tr.set_model(A, B, f, s_star, [a_star], ends, [10.0, 10.0])   # a blimp that brakes hard
    a, reached = tr.command([0.76, 0.22])
    assert reached and a[0] == a_star


def test_a_secant_against_the_thrust_is_not_planned_by():
    A, B, f, ends, braking = published([0.0, 0.3], -0.6)
    ends[0, 1] = f[1] + 0.01                          # "more reverse thrust lifts": a broken end
    law = MPCTracker(UNTIMED).set_model(A, B, f, [0.0, 0.3], [-0.6], ends, braking)
    np.testing.assert_array_equal(law.B_lo, B)
    np.testing.assert_allclose(law.B_hi, ((ends[1] - f) / 1.6).reshape(2, 1))


# --- 4. failures: reused plan, then the safe command ------------------------------------------------

def test_a_failed_solve_reuses_the_plan_then_gives_the_safe_command():
    tr = MPCTracker(UNTIMED, safe_command=-0.1)
    tr.set_model(A0, B0, np.zeros(2), np.zeros(2), [0.0])
    tr.command([0.5, 0.0])
    plan = tr.plan.copy()
    tr.configure(replace(tr.params, max_iter=1))            # one ADMM iteration: never converges
    got = [tr.command([0.5 + 0.05 * k, 0.1])[0][0] for k in range(1, tr.N + 2)]
    np.testing.assert_array_equal(got[:tr.N - 1], plan[1:])
    assert got[tr.N - 1:] == [-0.1, -0.1]
    assert tr.counts['reused_plan'] == tr.N - 1 and tr.counts['safe_command'] == 2
    assert tr.counts['max_iter_reached'] == tr.N + 1 and tr.counts['solved'] == 1
    tr.configure(replace(tr.params, max_iter=4000))
    tr.command([0.5, 0.0])
    assert tr.counts['solved'] == 2 and tr.plan is not None


def test_a_non_finite_state_reuses_the_plan_and_a_non_finite_model_is_rejected():
    tr = MPCTracker(UNTIMED)
    tr.set_model(A0, B0, np.zeros(2), np.zeros(2), [0.0])
    a0, _ = tr.command([0.5, 0.0])
    a1, _ = tr.command([np.nan, 0.0])
    assert a1[0] == tr.plan[1] and tr.counts['non_finite_state'] == 1 and tr.counts['reused_plan'] == 1
    with pytest.raises(ModelRejected, match='non-finite'):
        tr.set_model(np.array([[np.inf, DT], [0.0, 1.0]]), B0, np.zeros(2), np.zeros(2), [0.0])
    assert tr.law is None
    with pytest.raises(RuntimeError, match='set_model'):
        tr.command([0.5, 0.0])
    with pytest.raises(ModelRejected, match='controllable'):
        tr.set_model(np.eye(2), np.zeros((2, 1)), np.zeros(2), np.zeros(2), [0.0])


def test_solve_times_and_iterations_are_recorded():
    tr = MPCTracker(UNTIMED)
    tr.set_model(A0, B0, np.zeros(2), np.zeros(2), [0.0])
    for h in (-0.5, -0.25, 0.25, 0.5, 0.75):
        tr.command([h, 0.0])
    mean, p99 = tr.solve_time_summary()
    assert len(tr.solve_times) == len(tr.iterations) == 5 and 0 < mean <= p99
    assert np.isnan(time_summary([])[0])


def test_it_drops_in_where_the_supervisor_uses_an_lqr_tracker():
    sup = Supervisor(MPCTracker(UNTIMED), (-1.0, -0.6, -1.0), (1.0, 0.6, 1.0), safe_command=0.0,
                     model_timeout=10.0)
    sup.on_target(1.0, 7, np.array([0.3, 0.0]), np.array([0.0]))
    sup.on_jacobians(1.0, 7, A0, B0, A0 @ [0.3, 0.0])
    a = sup.command(1.5, np.array([0.0, 0.0]))
    assert sup.fallback == '' and 0.0 < a[0] <= 1.0 and sup.tracker.counts['solved'] == 1
    sup.on_target(2.0, 8, np.array([0.3, 0.0]), np.array([0.0]))
    sup.on_jacobians(2.0, 8, np.full((2, 2), np.nan), B0, np.zeros(2))
    assert sup.command(2.5, np.array([0.0, 0.0]))[0] == 0.0 and sup.fallback == 'rejected_model'


# --- settings ----------------------------------------------------------------------------------------

@pytest.mark.parametrize('field,value', [
    ('horizon', 1), ('R_delta', -1.0),
    ('slack_weight', float('nan')), ('reference', 'sometimes'), ('max_iter', 0), ('time_limit', 0.0),
    ('arrival_weight', float('inf')), ('R_away', 1.5), ('eps_rel', -1.0), ('motor_lag', -0.1),
])
def test_bad_parameters_are_named(field, value):
    with pytest.raises(ValueError, match=rf'^parameter mpc\.{field}: '):
        MPCParams(**{field: value}).validate()


def test_horizon_covers_three_seconds_by_default():
    assert MPCParams().horizon * DT >= 3.0


def test_min_time_of_the_double_integrator():
    assert min_time(0.0, 0.0, 1.0, 0.0, 1.0) == pytest.approx(2.0)     # accelerate 1 s, brake 1 s
    assert min_time(0.0, 0.0, 0.5, 1.0, 1.0) == pytest.approx(1.0)     # full acceleration only
    assert min_time(0.0, 1.0, 0.0, -1.0, 1.0) == pytest.approx(2.0)    # reverse through the start
    assert min_time(0.0, 0.0, 1.0, 0.0, 0.0) == np.inf
