"""Viable targets: the learner asks only for state-actions the blimp can reach and stop from."""
import numpy as np

from blimp_learning.apps.experiments.settings import flight_loop
from blimp_learning.online.linearise import model_predict
from blimp_learning.online.targets import viable_mask
from blimp_learning.online.viable import KAPPA, braking, viable

DT = 0.25


def constant_authority(up: float, down: float, sigma: float = 0.0):
    """A model of s' with a drag-free ḣ change of ``up`` (a > 0) or ``down`` (a < 0) per period at |a| = 1."""
    def predict(S, A):
        a = A[:, 0]
        dv = np.where(a >= 0, up, down) * a
        mean = np.column_stack([S[:, 0] + S[:, 1] * DT, S[:, 1] + dv])
        return mean, np.full_like(mean, sigma ** 2)
    return predict


def stop_height(h, v, a, up, down):
    """Brute force: the period of a at (h, v), then brake at full thrust period by period: the extreme h."""
    h, v = h + v * DT, v + (up if a >= 0 else down) * a
    acc = down if v > 0 else up
    while v * np.sign(v) > 0:
        v_next = v - np.sign(v) * acc
        if np.sign(v_next) != np.sign(v):
            h += v * (v / acc) * DT / 2   # the last partial period, decelerating to rest
            break
        h += (v + v_next) / 2 * DT
        v = v_next
    return h


def test_a_target_at_rest_inside_the_box_is_viable_and_one_outside_is_not():
    predict = constant_authority(0.04, 0.04)
    X = np.array([[0.0, 0.0, 0.1], [0.99, 0.0, 0.0], [1.01, 0.0, 0.0], [-1.2, 0.0, 0.0]])
    assert viable(predict, X, -1.0, 1.0, DT).tolist() == [True, True, False, False]


def test_the_stopping_test_agrees_with_braking_period_by_period():
    up, down = 0.04, 0.024          # the weaker reverse thrust brakes an upward target
    predict = constant_authority(up, down)
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(-0.6, 0.6, 400), rng.uniform(-1, 1, 400)])
    mask = viable(predict, X, -1.0, 1.0, DT)
    run_up = X[:, 0] - np.sign(X[:, 1]) * X[:, 1] ** 2 / (2 * np.where(X[:, 1] >= 0, up, down) / DT)
    stops = np.array([stop_height(h, v, a, up, down) for h, v, a in X])
    from_s_star = np.array([stop_height(h, v, -np.sign(v), up, down) for h, v, _ in X])  # the MPC's envelope
    inside = (np.minimum(run_up, stops) >= -1.0) & (np.maximum(run_up, stops) <= 1.0) \
        & (np.abs(from_s_star) <= 1.0)
    # The continuous stopping distance against the discrete one: they differ only at the edge.
    near_edge = (np.abs(np.abs(stops) - 1.0) < 0.05) | (np.abs(np.abs(run_up) - 1.0) < 0.05) \
        | (np.abs(np.abs(from_s_star) - 1.0) < 0.05)
    assert np.all(mask[~near_edge] == inside[~near_edge])
    assert 0.2 < mask.mean() < 0.8
    # Upward targets need more room above them than downward ones need below (weaker braking).
    fast = np.abs(X[:, 1]) > 0.4
    up_high, down_low = fast & (X[:, 1] > 0) & (X[:, 0] > 0), fast & (X[:, 1] < 0) & (X[:, 0] < 0)
    assert mask[up_high].mean() < mask[down_low].mean()


def test_a_target_the_mpc_envelope_forbids_is_not_viable_even_when_it_could_stop_where_it_is():
    def weak_near_the_ceiling(S, A):   # the reverse thrust halves above h = 0.8: β 0.16 → 0.08 m/s²
        mean, var = constant_authority(0.04, 0.04)(S, A)
        mean[:, 1] -= np.where((S[:, 0] >= 0.8) & (A[:, 0] < 0), 0.02 * A[:, 0], 0.0)
        return mean, var
    X = np.array([[0.3, 0.4, -1.0], [0.3, 0.3, -1.0]])
    # braking at 0.16 from s' = (0.4, 0.36) stops at 0.8: the old test passed both; the MPC's
    # envelope (β at the ceiling, 0.08) allows 0.33 m/s at h = 0.3: it never arrives at the first
    np.testing.assert_allclose(braking(weak_near_the_ceiling, -1.0, 1.0, -1.0, 1.0, DT), [0.08, 0.16])
    assert viable(weak_near_the_ceiling, X, -1.0, 1.0, DT).tolist() == [False, True]
    assert viable(constant_authority(0.04, 0.04), X, -1.0, 1.0, DT).tolist() == [True, True]


def test_uncertainty_shrinks_the_viable_set():
    X = np.column_stack([np.linspace(-1, 1, 201), np.full(201, 0.4), np.zeros(201)])
    sure = viable(constant_authority(0.04, 0.04), X, -1.0, 1.0, DT).sum()
    unsure = viable(constant_authority(0.04, 0.04, sigma=0.004), X, -1.0, 1.0, DT).sum()
    assert KAPPA > 0 and 0 < unsure < sure


def test_a_speed_the_thrust_cannot_hold_against_drag_is_never_viable():
    def dragging(S, A):   # terminal speed 0.3 m/s: above it the full thrust loses to drag
        v = S[:, 1]
        mean = np.column_stack([S[:, 0] + v * DT, v + 0.04 * A[:, 0] - 0.04 * v * np.abs(v) / 0.09])
        return mean, np.zeros_like(mean)
    X = np.array([[0.0, 0.2, 0.0], [0.0, 0.5, 0.0], [0.0, -0.5, 0.0]])
    assert viable(dragging, X, -1.0, 1.0, DT).tolist() == [True, False, False]


def test_no_target_outside_the_viable_set_is_ever_published():
    loop = flight_loop(seed=2, blimp={})
    learner, published = loop.learner, 0

    while loop.sim.t < 150.0:
        n = len(loop.record.publications)
        loop.step()
        if len(loop.record.publications) > n:
            _, pub = loop.record.publications[-1]
            x = np.concatenate([pub.s_star, pub.a_star])[None]
            predict = model_predict(learner.model, learner.fitted, learner.config)
            assert viable_mask(predict, learner.config, x, learner.lo, learner.hi)[0], (loop.sim.t, x)
            published += 1
    assert published > 40 and loop.learner.counts['reached'] > 5


def test_a_weaker_alternative_mean_counts_and_braking_is_the_authority_at_the_walls():
    predict = constant_authority(0.04, 0.04)
    X = np.column_stack([np.linspace(-1, 1, 201), np.full(201, 0.3), np.zeros(201)])
    strong = viable(predict, X, -1.0, 1.0, DT)
    weak_reverse = constant_authority(0.04, 0.024)
    predict.alternative = lambda S, A: weak_reverse(S, A)[0]   # the full GP: weaker reverse thrust
    cautious = viable(predict, X, -1.0, 1.0, DT)
    assert cautious.sum() < strong.sum() and not np.any(cautious & ~strong)
    # braking from rest: toward the ceiling by a_min (the weaker, alternative, reverse), the floor by a_max
    np.testing.assert_allclose(braking(predict, -1.0, 1.0, -1.0, 1.0, DT), [0.024 / DT, 0.04 / DT])
    # KAPPA standard deviations come off it
    np.testing.assert_allclose(braking(constant_authority(0.04, 0.04, sigma=0.004), -1.0, 1.0, -1.0, 1.0, DT),
                               [(0.04 - KAPPA * 0.004) / DT] * 2)
