"""The stopping envelope: its tangent rows against √(2 β d), and stoppable against braking step by step."""
import numpy as np
import pytest

from blimp_learning.control.envelope import MIN_BRAKING, TANGENTS, stoppable, tangent_rows

BETA, H_LO, H_HI = 0.084, -1.0, 1.0


def row_limit(h, beta=BETA, edge=H_HI):
    """The fastest ḣ toward the wall the rows allow at h: min over j of b_j − c_j h."""
    c, b = tangent_rows(beta, edge)
    return np.min(b[None] - c[None] * np.asarray(h)[:, None], axis=1)


def test_the_rows_bound_the_speed_from_outside_exact_at_the_tangents_and_within_5_percent_between():
    d = np.linspace(TANGENTS[0], TANGENTS[-1], 4001)
    exact = np.sqrt(2 * BETA * d)
    allowed = row_limit(H_HI - d)
    assert np.all(allowed >= exact - 1e-12)           # an outer approximation (the set is convex)
    assert np.max(allowed / exact) < 1.05
    np.testing.assert_allclose(row_limit(H_HI - TANGENTS), np.sqrt(2 * BETA * TANGENTS), rtol=1e-12)


def test_the_floor_rows_mirror_the_ceiling_rows():
    c, b = tangent_rows(0.13, -H_LO)       # rows −ḣ − c h ≤ b, in the floor's own sign
    h = np.linspace(-0.99, 0.5, 50)
    allowed_down = np.min(b[None] + c[None] * h[:, None], axis=1)
    np.testing.assert_allclose(allowed_down, row_limit(-h, 0.13, -H_LO))
    assert np.all(allowed_down >= np.sqrt(2 * 0.13 * (h - H_LO)) - 1e-12)


def test_no_braking_means_no_rows_and_a_blimp_that_cannot_brake_may_not_move_toward_a_wall():
    c, b = tangent_rows(None, H_HI)
    assert np.all(c == 0) and np.all(np.isinf(b))
    assert row_limit([0.0], beta=-0.5)[0] == pytest.approx(row_limit([0.0], beta=MIN_BRAKING)[0])
    assert row_limit([0.0], beta=-0.5)[0] < 0.07


def stops_inside(h, v, up, down, dt=1e-3):
    """Brute force: brake at a constant deceleration (``up`` toward the ceiling) until at rest."""
    beta = up if v > 0 else down
    while v * np.sign(v) > 0:
        h += v * dt
        v -= np.sign(v) * min(abs(v), beta * dt)
    return H_LO <= h <= H_HI


def test_stoppable_agrees_with_braking_until_at_rest():
    rng = np.random.default_rng(4)
    up, down = 0.084, 0.13
    S = np.column_stack([rng.uniform(-1, 1, 600), rng.uniform(-0.6, 0.6, 600)])
    got = np.array([stoppable(s, (up, down), H_LO, H_HI) for s in S])
    want = np.array([stops_inside(h, v, up, down) for h, v in S])
    room = np.where(S[:, 1] > 0, H_HI - S[:, 0], S[:, 0] - H_LO)
    edge = np.abs(S[:, 1] ** 2 / (2 * np.where(S[:, 1] > 0, up, down)) - room) < 2e-3
    assert np.all(got[~edge] == want[~edge]) and 0.3 < got.mean() < 0.9
    assert not stoppable([1.02, 0.0], (up, down), H_LO, H_HI)       # outside the box
    assert stoppable([0.9, 0.5], None, H_LO, H_HI)                   # no braking published: box only
