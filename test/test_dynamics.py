"""Physics of blimp_sim without ROS: equilibria, terminal speed, RK4 order, cart-pole equations, noise."""
import math

import numpy as np
import pytest

from blimp_sim.dynamics import BlimpHeave, Box, CartPole, ModelError, make_model
from blimp_sim.integrators import rk4

# --- blimp heave ----------------------------------------------------------------------------

#: The realistic blimp's rigid-body heave ODE alone: symmetric thrust, no lag, constant lift.
NO_EFFECTS = {'reverse_thrust_ratio': 1.0, 'tau_m': 0.0, 'L0_rate': 0.0, 'L0_walk': 0.0}


def rigid(**overrides):
    return BlimpHeave.realistic(**{**NO_EFFECTS, **overrides})


def test_presets_have_the_documented_periods_and_boxes():
    real, paper = BlimpHeave.realistic(), BlimpHeave.paper()
    assert real.dt == 0.25 and paper.dt == 0.2
    assert real.m_eff == pytest.approx(1.905)
    assert 0.2 <= real.k_T <= 0.4 and paper.k_T == 10.0 and paper.m == 1.0
    np.testing.assert_allclose(real.box.low, [-1, -0.6, -1])
    np.testing.assert_allclose(paper.box.high, [5, 1, 1])
    cp = CartPole.paper()
    assert cp.dt == 0.1
    np.testing.assert_allclose(cp.box.high, [0.05, 0.01, math.pi, 1.0, 1.0])


@pytest.mark.parametrize('L0', [0.037, -0.05])   # hover on reverse thrust, on forward thrust
def test_trim_without_drag_holds_height(L0):
    m = BlimpHeave.realistic(c1=0.0, c2=0.0, L0=L0, L0_rate=0.0)
    s = m.full_state([0.3, 0.0], m.trim_action())
    for _ in range(200):
        s = m.step(s, m.trim_action(), noise_free=True)
    np.testing.assert_allclose(s[:2], [0.3, 0.0], atol=1e-12)


def test_constant_net_force_without_drag_is_exact_parabola():
    # RK4 integrates a constant acceleration exactly: h = h0 + v0 t + ½ (F/m_eff) t².
    m = BlimpHeave.paper(c1=0.0, c2=0.0)
    s, n = np.array([1.0, -0.2]), 25
    for _ in range(n):
        s = m.step(s, 0.3, noise_free=True)
    t, acc = n * m.dt, 0.3 * 10.0 / 1.0
    np.testing.assert_allclose(s, [1.0 - 0.2 * t + 0.5 * acc * t * t, -0.2 + acc * t], rtol=1e-12)


# Terminal speeds take more room than the lab's 2.2 m: these fly without the walls.
FREE_AIR = {'h_min': -math.inf, 'h_max': math.inf}


@pytest.mark.parametrize('a', [1.0, 0.4, -0.7])
def test_terminal_velocity_matches_drag_coefficients(a):
    m = BlimpHeave.realistic(L0=0.0, **FREE_AIR)
    F = m.k_T * a * (1.0 if a > 0 else 0.6)          # the preset's reverse thrust ratio
    v_term = math.copysign((-m.c1 + math.sqrt(m.c1 ** 2 + 4 * m.c2 * abs(F))) / (2 * m.c2), F)
    s = np.zeros(3)
    for _ in range(400):   # 100 s, many time constants
        s = m.step(s, a, noise_free=True)
    assert s[1] == pytest.approx(v_term, abs=1e-9)
    assert s[2] == pytest.approx(F, abs=1e-12)        # the lagged thrust has settled


def test_realistic_full_thrust_speed_is_the_papers_0_7_m_per_s():
    s = np.zeros(3)
    m = BlimpHeave.realistic(L0=0.0, **FREE_AIR)
    for _ in range(400):
        s = m.step(s, 1.0, noise_free=True)
    assert 0.65 < s[1] < 0.8


def test_saturation_and_reverse_thrust_ratio():
    m = BlimpHeave.realistic(reverse_thrust_ratio=0.6)
    np.testing.assert_allclose(m.thrust(np.array([2.0, 0.5, -0.5, -3.0])), [0.3, 0.15, -0.09, -0.18])


def test_motor_lag_state_and_limit():
    lag = rigid(tau_m=0.2)
    assert lag.n_states == 3 and lag.n_observed == 2
    s = lag.step([0.0, 0.0, 0.0], 1.0, noise_free=True)
    assert 0 < s[2] < lag.k_T                         # thrust rises towards k_T
    # First-order lag from T = 0: T(dt) = k_T (1 − exp(−dt/τ_m)), RK4 to its truncation error.
    assert s[2] == pytest.approx(lag.k_T * (1 - math.exp(-0.25 / 0.2)), rel=1e-5)
    assert s[1] < rigid().step([0.0, 0.0], 1.0, noise_free=True)[1]
    fast = rigid(tau_m=1e-4, substeps=2000)
    np.testing.assert_allclose(fast.step([0.0, 0.0, 0.0], 1.0, noise_free=True)[:2],
                               rigid().step([0.0, 0.0], 1.0, noise_free=True), atol=2e-4)
    with pytest.raises(ValueError, match=r"\['h', 'hdot', 'T'\]"):
        lag.step([0.0, 0.0], 1.0)
    assert lag.observe([0.1, 0.2, 0.3], noise_free=True).tolist() == [0.1, 0.2]
    np.testing.assert_allclose(lag.full_state([0.1, 0.2], -0.5), [0.1, 0.2, -0.5 * lag.k_T])


def test_realistic_preset_has_the_real_effects():
    m = BlimpHeave.realistic()
    assert 0 < m.reverse_thrust_ratio < 1 and m.tau_m > 0 and m.L0_rate < 0 and m.L0_walk > 0
    assert m.n_states == 3
    paper = BlimpHeave.paper()
    assert (paper.reverse_thrust_ratio, paper.tau_m, paper.L0_rate, paper.L0_walk) == (1.0, 0.0, 0.0, 0.0)


def test_replaced_changes_one_parameter_and_keeps_the_rest():
    m = BlimpHeave.realistic()
    low = m.replaced(L0=-0.05)
    assert low.L0 == -0.05 and m.L0 == 0.02
    rest = {k for k in m.params if k != 'L0'}
    assert {k: low.params[k] for k in rest} == {k: m.params[k] for k in rest}
    with pytest.raises(ModelError, match='tau_m'):
        m.replaced(tau_m=-1.0)


def test_lift_drift():
    m = BlimpHeave.realistic(L0=0.01, L0_rate=0.001, L0_walk=0.0)
    for _ in range(8):
        m.advance_drift()
    assert m.L0 == pytest.approx(0.01 + 8 * 0.001 * 0.25)
    walks = []
    for _ in range(2):
        w = BlimpHeave.realistic(L0_walk=0.01)
        rng = np.random.default_rng(4)
        walks.append([w.advance_drift(rng) for _ in range(5)])
    assert walks[0] == walks[1] and len(set(walks[0])) == 5
    no_source = BlimpHeave.realistic(L0_walk=0.01, L0_rate=0.0)
    assert no_source.advance_drift() == 0.02   # no random source: no walk


def _rk4_order_ratios(model, s0, a, horizon, ns=(2, 4, 8)):
    f = model.derivative
    ref = rk4(f, np.asarray(s0, float), np.atleast_1d(a), horizon, 4096)
    errs = [np.max(np.abs(rk4(f, np.asarray(s0, float), np.atleast_1d(a), horizon, n) - ref)) for n in ns]
    return [errs[i] / errs[i + 1] for i in range(len(errs) - 1)]


def test_rk4_error_falls_16_fold_per_halving():
    # ḣ stays positive so the |ḣ|ḣ drag is smooth along the path.
    heave = _rk4_order_ratios(BlimpHeave.paper(), [0.0, 0.1], 0.8, 2.0, ns=(8, 16, 32, 64))
    cart = _rk4_order_ratios(CartPole.paper(mu_c=0.0, mu_p=0.0), [0.0, 0.0, 0.5, 0.5], 1.0, 0.3,
                             ns=(4, 8, 16, 32))
    print('RK4 error ratios per halving: heave', heave, 'cart-pole', cart)
    for r in heave + cart:
        assert 14.0 < r < 18.0


# --- cart-pole --------------------------------------------------------------------------------

def _classic_cartpole(state, F, g=9.8, mc=1.0, mp=0.1, hl=0.5):
    # Barto, Sutton & Anderson 1983 (frictionless), as in gym's classic_control cart-pole.
    x, xd, th, w = state
    total = mc + mp
    temp = (F + mp * hl * w * w * math.sin(th)) / total
    th_acc = (g * math.sin(th) - math.cos(th) * temp) / (hl * (4.0 / 3.0 - mp * math.cos(th) ** 2 / total))
    x_acc = temp - mp * hl * th_acc * math.cos(th) / total
    return np.array([xd, x_acc, w, th_acc])


def test_frictionless_cartpole_matches_classic_equations():
    model = CartPole.paper(mu_c=0.0, mu_p=0.0)
    rng = np.random.default_rng(0)
    S = rng.uniform([-1, -2, -math.pi, -5], [1, 2, math.pi, 5], size=(300, 4))
    F = rng.uniform(-10, 10, size=300)
    ours = model.derivative(S, F[:, None])
    classic = np.array([_classic_cartpole(s, f) for s, f in zip(S, F, strict=True)])
    np.testing.assert_allclose(ours, classic, rtol=0, atol=1e-9)
    # and one full period: the test's own RK4 of the classic equations
    for s, f in zip(S[:20], F[:20], strict=True):
        h, x = model.dt / model.substeps, s.copy()
        for _ in range(model.substeps):
            k1 = _classic_cartpole(x, f)
            k2 = _classic_cartpole(x + h / 2 * k1, f)
            k3 = _classic_cartpole(x + h / 2 * k2, f)
            k4 = _classic_cartpole(x + h * k3, f)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(model.step(s, f, noise_free=True), x, rtol=0, atol=1e-9)


def _newton_euler(state, F, g, mc, mp, hl, mu_c, mu_p):
    # Pole: uniform rod, half-length l, inertia mp l²/3 about its centre; unknowns (ẍ, θ̈, N_c).
    _, xd, th, w = state
    sn, cs = math.sin(th), math.cos(th)
    for sgn in (math.copysign(1.0, xd), -math.copysign(1.0, xd)):
        A = np.array([[mc + mp, mp * hl * cs, mu_c * sgn],          # horizontal, cart + pole
                      [0.0, mp * hl * sn, 1.0],                      # vertical: normal force
                      [mp * hl * cs, mp * hl * hl / 3 + mp * hl * hl, 0.0]])   # pole about the pivot
        b = np.array([F + mp * hl * w * w * sn, (mc + mp) * g - mp * hl * w * w * cs,
                      mp * g * hl * sn - mu_p * w])
        x_acc, th_acc, Nc = np.linalg.solve(A, b)
        if math.copysign(1.0, Nc * xd) == sgn:    # friction sign consistent with the solution
            return np.array([xd, x_acc, w, th_acc]), Nc
    raise AssertionError('no consistent friction sign')


def test_friction_cartpole_satisfies_newton_euler():
    p = dict(mu_c=0.3, mu_p=0.05)   # exaggerated so a wrong friction term shows
    model = CartPole.paper(**p)
    rng = np.random.default_rng(1)
    S = rng.uniform([-1, -2, -math.pi, -5], [1, 2, math.pi, 5], size=(200, 4))
    S[:20, 3] = rng.choice([-1, 1], 20) * rng.uniform(16, 25, 20)   # fast spin: N_c < 0 rows
    S[:20, 2] = rng.uniform(-0.5, 0.5, 20)
    F = rng.uniform(-10, 10, size=200)
    negative = 0
    for s, f in zip(S, F, strict=True):
        ref, Nc = _newton_euler(s, f, 9.8, 1.0, 0.1, 0.5, **p)
        negative += Nc < 0
        np.testing.assert_allclose(model.derivative(s, np.array([f])), ref, rtol=1e-10, atol=1e-10)
    assert negative >= 10


def test_force_is_clipped():
    m = CartPole.paper()
    s = np.array([0.0, 0.0, 0.1, 0.0])
    np.testing.assert_array_equal(m.step(s, 50.0, noise_free=True), m.step(s, 10.0, noise_free=True))


# --- noise, boxes, parameters -----------------------------------------------------------------

@pytest.mark.parametrize('model', [BlimpHeave.paper(), CartPole.paper()], ids=['blimp', 'cartpole'])
def test_noise_is_reproducible_by_seed(model):
    box = model.box
    X = box.sample(50, np.random.default_rng(9))
    a = model.transitions(X, rng=np.random.default_rng(7))
    b = model.transitions(X, rng=np.random.default_rng(7))
    c = model.transitions(X, rng=np.random.default_rng(8))
    clean = model.transitions(X)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c) and not np.array_equal(a, clean)
    seeded = [type(model)(**{**model.params, 'seed': 3}) for _ in range(2)]
    np.testing.assert_array_equal(seeded[0].transitions(X), seeded[1].transitions(X))
    np.testing.assert_array_equal(seeded[0].transitions(X, noise_free=True), clean)


def test_process_noise_has_the_set_spread():
    m = BlimpHeave.paper(process_noise_std=[0.02, 0.05])
    S = np.tile([0.5, 0.1], (4000, 1))
    d = m.step(S, 0.2, rng=np.random.default_rng(0)) - m.step(S, 0.2, noise_free=True)
    np.testing.assert_allclose(d.std(axis=0), [0.02, 0.05], rtol=0.05)
    obs = BlimpHeave.realistic().observe(np.zeros((4000, 3)), rng=np.random.default_rng(1))
    np.testing.assert_allclose(obs.std(axis=0), [0.01, 0.02], rtol=0.05)


def test_box_sample_grid_and_contains():
    box = Box([-1, -2, 0], [1, 2, 1], ['h', 'hdot', 'a'], 2)
    X = box.sample(1000, np.random.default_rng(0))
    assert X.shape == (1000, 3) and box.contains(X).all()
    assert np.allclose(X.min(0), box.low, atol=0.02) and np.allclose(X.max(0), box.high, atol=0.02)
    G = box.grid(3)
    assert G.shape == (27, 3) and box.contains(G).all()
    S, A = box.split(X)
    assert S.shape == (1000, 2) and A.shape == (1000, 1)
    assert not box.contains([[0, 0, 1.5]])[0]


def test_batch_step_equals_row_by_row():
    m = BlimpHeave.realistic()
    X = m.box.sample(10, np.random.default_rng(2))
    S = m.full_state(X[:, :2], X[:, 2])
    batch = m.step(S, X[:, 2], noise_free=True)
    rows = np.array([m.step(s, x[2], noise_free=True) for s, x in zip(S, X, strict=True)])
    np.testing.assert_array_equal(batch, rows)


@pytest.mark.parametrize('params, name', [({'dt': 0.0}, 'dt'), ({'m': -1.0}, "'m'"),
                                          ({'substeps': 0}, 'substeps'), ({'c2': float('nan')}, 'c2'),
                                          ({'process_noise_std': [0.1]}, 'process_noise_std'),
                                          ({'preset': 'moon'}, 'preset'), ({'k_t': 0.3}, 'k_t'),
                                          ({'tau_m': -0.1}, 'tau_m'), ({'tau_m': 0.001}, 'tau_m'),
                                          ({'tau_m': float('inf')}, 'tau_m'),
                                          ({'reverse_thrust_ratio': -0.5}, 'reverse_thrust_ratio'),
                                          ({'reverse_thrust_ratio': 'x'}, 'reverse_thrust_ratio'),
                                          ({'L0_rate': float('nan')}, 'L0_rate'),
                                          ({'L0_rate': 'x'}, 'L0_rate'), ({'L0_walk': -1e-4}, 'L0_walk'),
                                          ({'L0_walk': float('inf')}, 'L0_walk')])
def test_bad_parameters_name_the_parameter(params, name):
    with pytest.raises(ModelError, match=name):
        BlimpHeave.from_params(params)


def test_make_model_from_yaml_style_dict():
    assert isinstance(make_model({'model': 'cartpole'}), CartPole)
    m = make_model({'preset': 'paper', 'k_T': 8.0})
    assert isinstance(m, BlimpHeave) and m.k_T == 8.0 and m.dt == 0.2
    assert BlimpHeave(**m.params).params == m.params


@pytest.mark.parametrize('preset', ['realistic', 'paper'])
def test_one_states_derivative_is_the_batchs_bit_for_bit(preset):
    # The sim steps one state at a time through a float path (BlimpHeave._derivative_one).
    model = getattr(BlimpHeave, preset)()
    rng = np.random.default_rng(3)
    S = model.full_state(rng.uniform(-1.5, 1.5, (200, 2)), rng.uniform(-2.0, 2.0, (200, 1)))
    A = np.vstack([rng.uniform(-2.0, 2.0, (197, 1)), [[0.0], [-0.0], [1.0]]])
    batch = model.derivative(S, A)
    for s, a, d in zip(S, A, batch, strict=True):
        assert np.array_equal(model.derivative(s, a), d)
    one, rows = model.step(S[0], A[0], noise_free=True), model.step(S[:1], A[:1], noise_free=True)
    assert np.array_equal(one, rows[0])
