"""Scoring a flight: the held-out set of the states the blimp may visit (``loop.visitable_set``)."""
import numpy as np
import pytest

from blimp_learning.evaluation.flight import FlightLog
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


def test_braking_with_the_sim_after_the_rows_own_step_stops_every_row_near_the_box(sets):
    """viable's stop (docs/architecture.md §6): the transition a* at s*, then full thrust against ḣ'.

    Flown with the sim itself, period by period, every visitable row stops within 2 cm of the
    box (the discrete periods and the motor's lag at the switch), where a fifth of the uniform
    rows run 2 cm or more past it.
    """
    model, (U, _), (X, _) = sets

    def stop_from_s_next(Z):
        S, A = Z[:, :2], Z[:, 2:]
        return braked_extreme(model, model.step(model.full_state(S, A), A, noise_free=True))
    assert beyond_box(stop_from_s_next(X)).max() < 0.02
    assert np.mean(beyond_box(stop_from_s_next(U)) >= 0.02) > 0.15


class SteppedSim:
    """What FlightLog reads of a Simulation: t, observed, last_action, contacts."""

    def __init__(self):
        self.t, self.observed, self.last_action, self.contacts = 0.0, np.zeros(2), np.zeros(1), 0

    def step(self, h: float, a: float, touched: bool = False) -> None:
        self.t += 0.25
        self.observed, self.last_action = np.array([h, 0.0]), np.array([a])
        self.contacts += touched


class Learner:
    counts = {'reached': 3, 'abandoned': 1}
    reach_times = [2.0, 4.0, 9.0]


class Box:
    x_lo, x_hi = np.array([-1.0, -0.6, -1.0]), np.array([1.0, 0.6, 1.0])


class Tracker:
    solve_times = [0.001] * 98 + [0.006, 0.011]


def test_the_flight_log_records_each_step_once_and_summarises_the_flight():
    sim = SteppedSim()
    log = FlightLog(sim)
    assert not log.record() and log.h == []          # no step yet: the initial state is not logged
    for h, a, touched in ((0.0, 0.2, False), (1.04, 1.0, False), (1.06, -1.0, True), (-1.2, 0.5, False)):
        sim.step(h, a, touched)
        assert log.record() and not log.record()     # once per step, however often it is asked
    assert log.h == [0.0, 1.04, 1.06, -1.2] and log.commands == [0.2, 1.0, -1.0, 0.5]
    f = log.summary(Learner(), Box(), Tracker())
    assert f.outside == 0.5 and f.max_abs_h == 1.2 and f.contacts == 1      # 1.06 and -1.2 beyond 5 cm
    assert (f.reached, f.abandoned, f.median_reach, f.saturated) == (3, 1, 4.0, 0.5)
    assert f.solve_mean == pytest.approx(1.15) and f.solve_p99 == pytest.approx(6.05)   # ms, p99 interpolated
    assert np.isnan(log.summary(Learner(), Box(), None).solve_mean)   # the LQR has no solve times


def online_row(seed: int, rule: str, t: float, **values) -> tuple:
    """A runs.csv row of `blimp experiment online`: 1.0 in every column not given."""
    from blimp_learning.apps.experiments.online import COLUMNS
    values = {'seed': seed, 'rule': rule, 't': t, **values}
    return tuple(values.get(name, 1.0) for name in COLUMNS)


def test_the_online_summary_gives_both_sets_and_each_rules_flights_mean_and_worst_seed():
    from blimp_learning.apps.experiments.online import summarise
    rows = [online_row(0, 'paper', 60.0, visitable_learned_h=0.5, outside_share=0.0, max_abs_h=1.0),
            online_row(0, 'paper', 120.0, visitable_learned_h=0.4, visitable_learned_hdot=0.3,
                       outside_share=0.02, wall_contacts=0, targets_reached=8, solve_ms_mean=np.nan),
            online_row(1, 'paper', 120.0, visitable_learned_h=0.6, visitable_learned_hdot=0.5,
                       outside_share=0.04, wall_contacts=3, targets_reached=4, solve_ms_mean=np.nan)]
    text = summarise(rows, ['paper'], [0, 1])
    assert '| visitable h, ḣ: learned / nominal (max) |' in text.splitlines()[0]
    at_120 = next(line for line in text.splitlines() if line.startswith('| paper | 120 |'))
    assert at_120.endswith('| 0.50 (0.60), 0.40 (0.50) |')
    flights = next(line for line in text.splitlines()[4:] if line.startswith('| paper |'))
    cells = [c.strip() for c in flights.strip('|').split('|')]
    # outside [%], max |h|, contacts, reached (worst: fewest), abandoned, median reach, saturated, solves
    assert cells == ['paper', '3.0 (4.0)', '1.00 (1.00)', '1.5 (3.0)', '6.0 (4.0)', '1.0 (1.0)', '1.0 (1.0)',
                     '100.0 (100.0)', '–', '1.00 (1.00)']
    assert 'Flights to 120 s' in text


def test_the_online_experiment_writes_both_scores_and_the_flight_of_each_checkpoint(tmp_path):
    import csv

    from blimp_learning.apps.cli import main
    from blimp_learning.apps.experiments.online import COLUMNS
    assert main(['experiment', 'online', '--seeds', '1', '--rules', 'paper', '--duration', '45',
                 '--out', str(tmp_path)]) == 0
    with open(tmp_path / 'runs.csv', newline='') as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == COLUMNS
        (row,) = list(reader)
    box, visitable = ([float(row[f'{s}learned_{o}']) for o in ('h', 'hdot')] for s in ('', 'visitable_'))
    assert np.all(np.isfinite(box + visitable)) and box != visitable
    assert 0 <= float(row['outside_share']) <= 1 and 0 < float(row['max_abs_h']) < 1.2
    assert int(row['targets_reached']) + int(row['targets_abandoned']) >= 1
    assert 0 < float(row['saturated_share']) < 1
    assert 0 < float(row['solve_ms_mean']) <= float(row['solve_ms_p99'])   # the MPC's solves
    assert 'wall contacts' in (tmp_path / 'summary.md').read_text()


class WeightedModel:
    """A model of s' that predicts its guard weights: what the guard changes shows in its error."""

    def __init__(self, weight: float):
        self.n_state, self.gp_weight, self.gp_mix = 2, np.full(2, weight), np.zeros((2, 2))

    def predict(self, S, A):
        return np.tile(self.gp_weight, (len(S), 1)), None


def test_each_set_is_scored_by_the_guarded_reference_before_its_guard_is_removed():
    from blimp_learning.apps.experiments.online import score

    class Learner:
        fitted, n_states, model = True, 2, WeightedModel(0.2)

        def exact_reference(self):
            return WeightedModel(0.5)
    test = (np.zeros((3, 3)), np.zeros((3, 2)))
    for learned, exact, raw in score(Learner(), [test, test]):   # RMSE against s' = 0: the weights
        assert learned.tolist() == [0.2, 0.2] and exact.tolist() == [0.5, 0.5] and raw.tolist() == [1, 1]
