"""The paper's online experiment (Fig. 4) in simulation, through the real nodes, in flight time.

For each seed and each rule, the demo graph — sim (lockstep, /clock), learner, LQR controller —
runs in one process over DDS, the controller reaching each target (nothing is teleported). At
fixed flight times (``evaluation.loop.FLIGHT_CHECKPOINTS``) the learner's published model is
scored on two held-out sets against the noise-free simulator as it is at that moment (a drifting
lift's current value): the whole box (``loop.held_out_set``) and the states the blimp may visit
(``loop.visitable_set``: the box's rows it can reach and stop from by the sim's own dynamics), beside

- the nominal linear model (config/learner.yaml's prior_A, prior_B) on the same set, and
- the reference: the same hyperparameters and guard weights, conditioned exactly on every in-box
  transition flown so far (what the learner would have with no budget), and that exact model
  with the GP's full residual on every output (no guard).

Each row also has the flight so far (``evaluation.flight``: time outside the box, wall contacts,
targets, saturated commands, the controller's solve time), from the sim's steps as flown.

Output: runs.csv (a row per seed, rule and checkpoint), learning_curve.png (learned / nominal
error against flight time) and summary.md (the ratios, paired Wilcoxon tests of each rule
against random targets, and the flights per rule: mean and worst seed). ``--jobs N`` flies N at
once (``parallel``: a process pool, or a Dask cluster with ``--backend dask``), each flight on
its own ROS domain; runs.csv is the same (but for the MPC's solve times, which are the machine's).
"""
import argparse
import csv
import os
from pathlib import Path

import numpy as np

from blimp_learning.apps.experiments import parallel
from blimp_learning.evaluation.flight import OUTSIDE_MARGIN, FlightLog
from blimp_learning.evaluation.loop import FLIGHT_CHECKPOINTS, held_out_set, nominal_rmse, rmse, visitable_set
from blimp_learning.evaluation.plots import learning_curve
from blimp_learning.online.guard import unguarded
from blimp_learning.share import config_dir

OUTPUTS = ('h', 'hdot')
#: FlightSummary field -> runs.csv column: the flight from its start to the checkpoint.
FLIGHT_COLUMNS = {'outside': 'outside_share', 'max_abs_h': 'max_abs_h', 'contacts': 'wall_contacts',
                  'reached': 'targets_reached', 'abandoned': 'targets_abandoned',
                  'median_reach': 'median_reach_s', 'saturated': 'saturated_share',
                  'solve_mean': 'solve_ms_mean', 'solve_p99': 'solve_ms_p99'}
SCORES = ('learned', 'exact', 'raw', 'nominal')
COLUMNS = ('seed', 'rule', 't', 'active_set', 'posterior',
           *(f'{k}_{o}' for k in SCORES for o in OUTPUTS),
           *(f'visitable_{k}_{o}' for k in SCORES for o in OUTPUTS), *FLIGHT_COLUMNS.values())


def score(learner, tests: list) -> list:
    """Per test set (X, S1): (learned, exact reference, exact without guard) RMSE (n,) each.

    NaN rows if there is no model yet. The exact reference is built once for all the sets.
    """
    nan = np.full(learner.n_states, np.nan)
    if not learner.fitted:
        return [(nan, nan, nan) for _ in tests]
    ref = learner.exact_reference()
    exact = [rmse(ref, *test) for test in tests]
    raw = unguarded(ref)   # in place: after the guarded reference's errors
    return [(rmse(learner.model, *test), e, rmse(raw, *test)) for test, e in zip(tests, exact, strict=True)]


def run_once(seed: int, rule: str, duration: float, config_dir: Path, n_test: int = 500) -> list:
    """One closed-loop run: a row (COLUMNS without seed and rule) per checkpoint ≤ duration."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'   # in-process only: no crosstalk
    from blimp_learning.ros.graph import LockstepGraph

    with LockstepGraph(config_dir, None, seed, rule) as graph:
        sim, core, ctrl = graph.sim, graph.learner.learner, graph.controller
        checkpoints = [c for c in FLIGHT_CHECKPOINTS if c <= duration] or [duration]
        rows, t0, log = [], sim.sim.t, FlightLog(sim.sim)
        while checkpoints:
            graph.spin_once()
            if sim.failed:   # non-finite physics: the sim holds its state, so time would stall here
                raise SystemExit(f'blimp experiment online: sim.yaml: {sim.failure}')
            log.record()
            if sim.sim.t - t0 >= checkpoints[0]:
                # The blimp as it is now: with a drifting lift, the dynamics of this moment.
                tests = [draw(sim.sim.model, n_test, 10_000 + seed) for draw in (held_out_set, visitable_set)]
                errors = [e for scored, test in zip(score(core, tests), tests, strict=True)
                          for e in (*scored, nominal_rmse(core.config, *test))]   # SCORES per set
                flight = log.summary(core, ctrl.config, ctrl.tracker)
                rows.append((checkpoints.pop(0), len(core.active), len(core.posterior),
                             *np.concatenate(errors), *(getattr(flight, k) for k in FLIGHT_COLUMNS)))
        return rows


def _column(rows: list, rule: str, t: float, name: str, seeds: list) -> np.ndarray:
    """The named column at checkpoint t for each seed (NaN where a run has no such row)."""
    k = COLUMNS.index(name)
    by_seed = {row[0]: row[k] for row in rows if row[1] == rule and row[2] == t}
    return np.array([by_seed.get(s, np.nan) for s in seeds], dtype=float)


def _ratio(rows, rule, t, num: str, den: str, output: str, seeds) -> np.ndarray:
    """Per seed: column ``num_output`` over ``den_output`` at checkpoint t."""
    return _column(rows, rule, t, f'{num}_{output}', seeds) / _column(rows, rule, t, f'{den}_{output}', seeds)


def summarise(rows: list, rules: list, seeds: list) -> str:
    """Markdown: error ratios per checkpoint and rule, and paired tests against random targets."""
    from scipy.stats import wilcoxon
    times = sorted({row[2] for row in rows})
    lines = ['| rule | flight time [s] | points (active / posterior) | h: learned / nominal (max) | '
             'ḣ: learned / nominal (max) | h, ḣ: learned / exact all-data | h, ḣ: exact all-data without '
             'guard / nominal | visitable h, ḣ: learned / nominal (max) |', '|---' * 8 + '|']
    for r in rules:
        for t in times:
            h, hd = (_ratio(rows, r, t, 'learned', 'nominal', o, seeds) for o in OUTPUTS)
            if not np.any(np.isfinite(h)):
                lines.append(f'| {r} | {t:.0f} | – | no model yet | | | | |')
                continue
            ref = [np.nanmean(_ratio(rows, r, t, 'learned', 'exact', o, seeds)) for o in OUTPUTS]
            raw = [np.nanmean(_ratio(rows, r, t, 'raw', 'nominal', o, seeds)) for o in OUTPUTS]
            act, post = (np.nanmean(_column(rows, r, t, k, seeds)) for k in ('active_set', 'posterior'))
            visitable = (_ratio(rows, r, t, 'visitable_learned', 'visitable_nominal', o, seeds)
                         for o in OUTPUTS)
            lines.append(f'| {r} | {t:.0f} | {act:.0f} / {post:.0f} '
                         f'| {np.nanmean(h):.2f} ({np.nanmax(h):.2f}) '
                         f'| {np.nanmean(hd):.2f} ({np.nanmax(hd):.2f}) '
                         f'| {ref[0]:.2f}, {ref[1]:.2f} | {raw[0]:.2f}, {raw[1]:.2f} '
                         f'| {", ".join(_mean_worst(v, np.nanmax) for v in visitable)} |')
    out = '\n'.join(lines) + '\n\n' + flight_table(rows, rules, seeds)
    if 'random' not in rules or len(seeds) < 2:
        return out
    out += '\n\nPaired over seeds against random targets (learned error: ratio of means, wins, Wilcoxon p):\n'
    for r in (r for r in rules if r != 'random'):
        for t in times:
            parts = []
            for o in OUTPUTS:
                a = _column(rows, r, t, f'learned_{o}', seeds)
                b = _column(rows, 'random', t, f'learned_{o}', seeds)
                ok = np.isfinite(a) & np.isfinite(b)
                if ok.sum() >= 2:
                    p = wilcoxon(a[ok], b[ok]).pvalue if np.any(a[ok] != b[ok]) else 1.0
                    wins = int(np.sum(a[ok] < b[ok]))
                    parts.append(f'{o} {a[ok].mean() / b[ok].mean():.2f} ({wins}/{ok.sum()}, p {p:.3f})')
            if parts:
                out += f'- {r} at {t:.0f} s: ' + '; '.join(parts) + '\n'
    return out


def _mean_worst(values: np.ndarray, worst, scale: float = 1.0, digits: int = 2) -> str:
    """'mean (worst)' of one figure over seeds, ``worst`` (np.nanmax, np.nanmin) picking; '–' if none."""
    values = scale * np.asarray(values, dtype=float)
    if not np.any(np.isfinite(values)):
        return '–'
    return f'{np.nanmean(values):.{digits}f} ({worst(values):.{digits}f})'


#: The flight table's columns: (runs.csv column, header, the worst seed's pick, scale, digits).
FLIGHT_TABLE = (
    ('outside_share', f'outside the box by > {100 * OUTSIDE_MARGIN:.0f} cm [%]', np.nanmax, 100.0, 1),
    ('max_abs_h', 'max \\|h\\| [m]', np.nanmax, 1.0, 2),
    ('wall_contacts', 'wall contacts', np.nanmax, 1.0, 1),
    ('targets_reached', 'targets reached', np.nanmin, 1.0, 1),
    ('targets_abandoned', 'abandoned', np.nanmax, 1.0, 1),
    ('median_reach_s', 'median time to reach [s]', np.nanmax, 1.0, 1),
    ('saturated_share', 'saturated commands [%]', np.nanmax, 100.0, 1),
    ('solve_ms_mean', 'solve mean [ms]', np.nanmax, 1.0, 2),
    ('solve_ms_p99', 'solve p99 [ms]', np.nanmax, 1.0, 2),
)


def flight_table(rows: list, rules: list, seeds: list) -> str:
    """Markdown: each rule's flights to the last checkpoint, every figure's mean over seeds (worst seed)."""
    t = max(row[2] for row in rows)
    lines = [f'Flights to {t:.0f} s (mean over seeds, worst seed in brackets; solve times: the MPC '
             'controller\'s, – for the LQR):', '',
             '| rule | ' + ' | '.join(head for _, head, *_ in FLIGHT_TABLE) + ' |',
             '|---|' + '---|' * len(FLIGHT_TABLE)]
    for r in rules:
        cells = [_mean_worst(_column(rows, r, t, name, seeds), worst, scale, digits)
                 for name, _, worst, scale, digits in FLIGHT_TABLE]
        lines.append(f'| {r} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def plot(rows: list, rules: list, seeds: list, path: Path) -> None:
    """Mean learned / nominal error ± std against flight time, one panel per output."""
    times = sorted({row[2] for row in rows})

    def draw(ax, j):
        o = OUTPUTS[j]
        for r in rules:
            ratio = np.array([_ratio(rows, r, t, 'learned', 'nominal', o, seeds) for t in times])
            mean, sd = np.nanmean(ratio, axis=1), np.nanstd(ratio, axis=1)
            line, = ax.plot(times, mean, 'o-', label=r)
            ax.fill_between(times, mean - sd, mean + sd, alpha=0.2, color=line.get_color())
            raw = [np.nanmean(_ratio(rows, r, t, 'raw', 'nominal', o, seeds)) for t in times]
            ax.plot(times, raw, ':', color=line.get_color(), label=f'{r}: exact all-data GP, no guard')
        ax.axhline(1.0, color='k', ls='--', lw=1, label='nominal model')
    labels = [f'RMSE of next {name} / nominal' for name in ('$h$', r'$\dot h$')]
    learning_curve(path, draw, 'flight time [s]', labels,
                   'online learning through the closed loop, in flight time', legend='each',
                   figsize=(10, 3.8))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `blimp experiment online`."""
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--first-seed', type=int, default=0, help='seeds first-seed … first-seed + seeds − 1')
    parser.add_argument('--rules', nargs='+', default=['paper', 'random'])
    parser.add_argument('--duration', type=float, default=300.0, help='simulated seconds per run')
    parser.add_argument('--quick', action='store_true', help='2 seeds, 60 s: a smoke run')
    parser.add_argument('--config-dir', default=str(config_dir()))
    parser.add_argument('--out', default='results/online')
    parallel.add_arguments(parser)


def _progress(task: tuple, got: list) -> str:
    s, r = task[:2]
    last = got[-1]   # the last checkpoint's row
    return (f'seed {s} {r:8s}: at {last[0]:.0f} s {last[1]} points, {last[2]} transitions; '
            f'learned / nominal h {last[3] / last[9]:.2f}, ḣ {last[4] / last[10]:.2f}')


def run(args) -> int:
    """Run every (seed, rule), write runs.csv, learning_curve.png and summary.md under --out."""
    seeds = list(range(args.first_seed, args.first_seed + (2 if args.quick else args.seeds)))
    duration = 60.0 if args.quick else args.duration
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [(s, r, duration, Path(args.config_dir)) for s in seeds for r in args.rules]
    flown = parallel.run_flights(run_once, tasks, args.jobs, args.backend, args.scheduler,
                                 label=lambda i, got: _progress(tasks[i], got))
    rows = [(task[0], task[1], *row) for task, (got, _, _) in zip(tasks, flown, strict=True) for row in got]
    with open(out / 'runs.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    plot(rows, args.rules, seeds, out / 'learning_curve.png')
    summary = summarise(rows, args.rules, seeds)
    (out / 'summary.md').write_text(
        f'# Online learning through the closed loop, in flight time\n\n{len(seeds)} seeds '
        f'({seeds[0]}–{seeds[-1]}), {duration:.0f} simulated s per run, config folder {args.config_dir}, '
        f'RMSE of the learned s\' on 500 held-out state-actions of the sim\'s box against the '
        f'noise-free simulator, as a ratio to the nominal model\'s on the same set (max over seeds '
        f'in brackets); "visitable": on 500 of the box\'s state-actions the blimp can reach and stop '
        f'from by the sim\'s own dynamics (evaluation.loop.visitable_set).\n\n{summary}\n\n'
        f'![learning curve](learning_curve.png)\n')
    print(summary)
    return 0
