"""Running the offline experiments: methods × seeds through the ActiveLearner, rows to a CSV.

One seed fixes the initial points, the candidate pool and the test sets, shared by every
method (as the paper's "same initial training data"); each method's observation noise and
random picks come from its own stream of the same seed.
"""
import csv
import sys
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np

from blimp_learning.active import ActiveLearner
from blimp_learning.gp import DynamicsModel


@dataclass(frozen=True)
class Method:
    """One row of a figure: a model (output, coupled) with a selection rule over a pool."""

    name: str
    rule: str
    output: str = 'next'
    coupled: bool = True
    pool: str = 'uniform'          # 'uniform' candidates from the box, or 'lattice' (grid_design)
    label: str = ''


@dataclass
class Setup:
    """What an experiment fixes: simulator, sizes, noise floor, fit settings, output units."""

    name: str
    sim: object
    n_init: int
    budget: int
    n_candidates: int
    tests: Dict[str, int]                 # test-set name -> size
    noise_floor: Sequence[float]
    output_names: Sequence[str]
    output_units: Sequence[str]
    output_scale: Sequence[float]         # data units -> reported units (m -> cm: 100)
    refit_every: int = 4
    refit_at: Optional[Sequence[int]] = None   # refit sizes; overrides refit_every
    restarts: int = 2
    max_iter: int = 500
    length_floor: float = 0.0             # GP length scales ≥ this fraction of each box side (0: none)
    ref_size: int = 200
    lattice: Optional[np.ndarray] = None  # candidates of the 'lattice' pool
    extra: dict = field(default_factory=dict)


def seed_data(setup: Setup, seed: int) -> dict:
    """Initial points, their noisy next states, the uniform pool and the test sets of one seed."""
    rng = np.random.default_rng([seed, 0])
    box, sim = setup.sim.box, setup.sim
    X0 = box.sample(setup.n_init, rng)
    data = {'X0': X0, 'Y0': sim.transitions(X0, rng=rng), 'uniform': box.sample(setup.n_candidates, rng)}
    data['tests'] = {}
    for name, size in setup.tests.items():
        Xt = box.sample(size, rng)
        data['tests'][name] = (Xt, sim.transitions(Xt, noise_free=True))
    return data


def run_method(setup: Setup, method: Method, seed: int, data: dict, index: int):
    """One learning curve: (rows of the CSV, the ActiveLearner after the run)."""
    box = setup.sim.box
    length_floor = setup.length_floor * (box.high - box.low) if setup.length_floor > 0 else None
    model = DynamicsModel(box.n_states, box.n_actions, output=method.output, coupled=method.coupled,
                          restarts=setup.restarts, seed=seed, noise_floor=list(setup.noise_floor),
                          max_iter=setup.max_iter, length_floor=length_floor)
    candidates = data['uniform'] if method.pool == 'uniform' else setup.lattice

    def observe(X, rng):
        return setup.sim.transitions(X, rng=rng)

    learner = ActiveLearner(model, candidates, observe, rule=method.rule, refit_every=setup.refit_every,
                            refit_at=setup.refit_at,
                            budget=setup.budget, test_sets=data['tests'],
                            seed=int(np.random.SeedSequence([seed, index + 1]).generate_state(1)[0]),
                            ref_size=setup.ref_size)
    history = learner.run(data['X0'], data['Y0'])
    scale = np.asarray(setup.output_scale, dtype=float)
    rows = []
    for rec in history:
        row = {'seed': seed, 'method': method.name, 'n_points': rec['n_points']}
        for test, err in rec['rmse'].items():
            for name, e in zip(setup.output_names, err * scale, strict=True):
                row[f'rmse_{test}_{name}'] = _round(e, 5)
        row.update(max_gain=_round(rec['max_gain'], 5), fit_time=_round(rec['fit_time'], 3),
                   refit=int(rec['refit']))
        rows.append(row)
    return rows, learner


def _round(x: float, digits: int) -> float:
    """Round to ``digits`` significant digits: the CSV stays small, the statistics unchanged."""
    return float(f'{float(x):.{digits}g}')


def columns(setup: Setup) -> List[str]:
    """CSV header: seed, method, n_points, rmse_<test>_<output>..., max_gain, fit_time, refit."""
    rm = [f'rmse_{t}_{o}' for t in setup.tests for o in setup.output_names]
    return ['seed', 'method', 'n_points'] + rm + ['max_gain', 'fit_time', 'refit']


def run_all(setup: Setup, methods: Sequence[Method], seeds: Sequence[int], csv_path, keep_seed: int = None,
            points_path=None):
    """Every method on every seed; rows appended to csv_path as each seed finishes.

    Returns (all rows, {method name: training inputs (n, D)} of ``keep_seed`` (default: the
    first seed)); those inputs also go to ``points_path`` (a CSV: method, then the box's
    columns) so a report can be redrawn from the files alone. A progress line per seed, with
    each method's final error and wall time, goes to stderr.
    """
    keep_seed = seeds[0] if keep_seed is None else keep_seed
    all_rows, kept = [], {}
    cols = columns(setup)
    key = f'rmse_{list(setup.tests)[-1]}_{setup.output_names[0]}'
    t_start = time.perf_counter()
    with open(csv_path, 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=cols)
        writer.writeheader()
        for j, seed in enumerate(seeds):
            t0 = time.perf_counter()
            data = seed_data(setup, seed)
            finals = []
            for i, method in enumerate(methods):
                t1 = time.perf_counter()
                rows, learner = run_method(setup, method, seed, data, i)
                writer.writerows(rows)
                all_rows.extend(rows)
                if seed == keep_seed:
                    kept[method.name] = learner.X_.copy()
                    if points_path is not None:
                        write_points(points_path, kept, setup.sim.box.names)
                finals.append(f'{method.name} {rows[-1][key]:.3g} ({time.perf_counter() - t1:.0f} s)')
            fh.flush()
            done = time.perf_counter() - t_start
            to_go = done / (j + 1) * (len(seeds) - j - 1)
            print(f'[{setup.name}] seed {seed} ({j + 1}/{len(seeds)}) in {time.perf_counter() - t0:.0f} s, '
                  f'total {done / 60:.1f} min, about {to_go / 60:.0f} min to go; '
                  f'final {key}: ' + ', '.join(finals), file=sys.stderr, flush=True)
    return all_rows, kept


def write_points(path, kept: Dict[str, np.ndarray], names: Sequence[str]) -> None:
    """{method: training inputs (n, D)} to a CSV with columns method, *names (in run order)."""
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['method', *names])
        for name, X in kept.items():
            w.writerows([name, *(f'{v:.6g}' for v in x)] for x in X)


def read_points(path) -> Dict[str, np.ndarray]:
    """The inverse of :func:`write_points`."""
    out: Dict[str, list] = {}
    with open(path, newline='') as fh:
        r = csv.reader(fh)
        next(r)
        for row in r:
            out.setdefault(row[0], []).append([float(v) for v in row[1:]])
    return {k: np.array(v) for k, v in out.items()}


def read_rows(path) -> List[dict]:
    """Rows of a runs.csv as dicts (values as strings; the report converts what it reads)."""
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))
