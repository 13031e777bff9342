"""Scoring a flight: the held-out set of the states the blimp may visit (``loop.visitable_set``)."""
import numpy as np
import pytest

from blimp_learning.evaluation.loop import held_out_set, visitable_set
from blimp_learning.online.viable import viable
from blimp_sim.dynamics import BlimpHeave

H_LO, H_HI = -1.0, 1.0   # the realistic preset's box


@pytest.fixture(scope='module')
def sets():
    """(model, uniform set, visitable set) of the realistic blimp, 500 rows each, one seed."""
    model = BlimpHeave.realistic()
    return model, held_out_set(model, 500, seed=4), visitable_set(model, 500, seed=4)


def braked_extreme(model, x) -> np.ndarray:
    """Brute force with the sim: from full states x (n, 3), full thrust against ḣ period by period
    until ḣ changes sign; the last height before it did (n,)."""
    toward = np.sign(x[:, 1])
    extreme, moving = x[:, 0].copy(), toward != 0
    while moving.any():
        x = model.step(x, -toward[:, None], noise_free=True)
        moving &= np.sign(x[:, 1]) == toward
        extreme = np.where(moving, x[:, 0], extreme)
    return extreme


def beyond_box(h) -> np.ndarray:
    return np.maximum(np.maximum(h - H_HI, H_LO - h), 0.0)


def test_every_row_is_viable_by_the_sims_own_dynamics_and_its_step_is_free(sets):
    model, _, (X, S1) = sets
    assert X.shape == (500, 3) and S1.shape == (500, 2)

    def predict(S, A):   # written again here: the sim's noise-free s', no uncertainty
        S1, _ = model.transitions_with_contact(np.column_stack([S, A]), noise_free=True)
        return S1, np.zeros_like(S1)
    assert viable(predict, X, H_LO, H_HI, model.dt).all()
    S1_again, touched = model.transitions_with_contact(X, noise_free=True)
    assert not touched.any() and np.array_equal(S1_again, S1)
    assert np.all(model.box.contains(X))


def test_the_same_seed_gives_the_same_set_and_another_seed_another():
    model = BlimpHeave.realistic()
    X, S1 = visitable_set(model, 200, seed=9)
    X2, S2 = visitable_set(model, 200, seed=9)
    assert np.array_equal(X, X2) and np.array_equal(S1, S2)
    assert not np.array_equal(X, visitable_set(model, 200, seed=10)[0])


def test_the_set_leaves_out_fast_states_near_the_walls_that_the_uniform_one_has(sets):
    _, (U, _), (X, _) = sets

    def fast_toward_a_wall(Z):
        return int(np.sum(((Z[:, 0] > 0.6) & (Z[:, 1] > 0.3)) | ((Z[:, 0] < -0.6) & (Z[:, 1] < -0.3))))
    assert fast_toward_a_wall(U) >= 20 and fast_toward_a_wall(X) <= fast_toward_a_wall(U) // 5
    # Beyond what the thrust holds against drag nothing is viable: the visitable speeds are narrower.
    assert np.abs(X[:, 1]).max() < 0.5 < np.abs(U[:, 1]).max()


def test_braking_with_the_sim_stops_every_row_inside_the_box_and_not_every_uniform_one(sets):
    """viable's stop: one period at ḣ*, then full thrust against it (docs/architecture.md §6).

    Flown with the sim itself, period by period, every visitable row stops within 2 cm of the
    box (the discrete periods and the motor's lag at the switch: 1.7 cm at most over seeds 0-8),
    where a fifth of the uniform rows run 2 cm or more past it.
    """
    model, (U, _), (X, _) = sets

    def stop_after_one_period_at_hdot_star(Z):
        S, A = Z[:, :2], Z[:, 2:]
        ahead = S + np.column_stack([S[:, 1] * model.dt, np.zeros(len(S))])
        return braked_extreme(model, model.full_state(ahead, A))
    assert beyond_box(stop_after_one_period_at_hdot_star(X)).max() < 0.02
    assert np.mean(beyond_box(stop_after_one_period_at_hdot_star(U)) >= 0.02) > 0.15


def test_from_the_rows_own_next_state_the_blimp_brakes_within_8_cm_of_the_box(sets):
    """The transition itself, then the braking: viable brakes from ḣ*, the step at a* ends at ḣ'.

    A target accelerating toward a wall (a* = 0.87 at ḣ* = 0.18 m/s ends its period at 0.21)
    stops past the box by up to 7.8 cm over seeds 0-8, inside the walls at ±1.1 m.
    """
    model, (U, _), (X, _) = sets

    def stop_from_s_next(Z):
        S, A = Z[:, :2], Z[:, 2:]
        return braked_extreme(model, model.step(model.full_state(S, A), A, noise_free=True))
    assert beyond_box(stop_from_s_next(X)).max() < 0.08
    assert np.mean(beyond_box(stop_from_s_next(U)) >= 0.08) > 0.05
