"""The paper's online experiment (Fig. 4) in simulation, through the real nodes, in flight time.

For each seed and each rule, the demo graph — sim (lockstep, /clock), learner, LQR controller —
runs in one process over DDS, the controller reaching each target (nothing is teleported). At
fixed flight times (``evaluation.loop.FLIGHT_CHECKPOINTS``) the learner's published model is
scored on a held-out set of
the simulated blimp's box against the noise-free simulator as it is at that moment (a drifting
lift's current value), beside

- the nominal linear model (config/learner.yaml's prior_A, prior_B) on the same set, and
- the reference: the same hyperparameters and guard weights, conditioned exactly on every in-box
  transition flown so far (what the learner would have with no budget), and that exact model
  with the GP's full residual on every output (no guard).

Output: runs.csv (a row per seed, rule and checkpoint), learning_curve.png (learned / nominal
error against flight time) and summary.md (the ratios, and paired Wilcoxon tests of each rule
against random targets). ``--jobs N`` flies N at once (``parallel``: a process pool, or a Dask
cluster with ``--backend dask``), each flight on its own ROS domain; runs.csv is the same.
"""
import argparse
import csv
import os
from pathlib import Path

import numpy as np

from blimp_learning.apps.experiments import parallel
from blimp_learning.evaluation.loop import FLIGHT_CHECKPOINTS, held_out_set, nominal_rmse, rmse
from blimp_learning.evaluation.plots import learning_curve
from blimp_learning.online.guard import unguarded
from blimp_learning.share import config_dir

OUTPUTS = ('h', 'hdot')
COLUMNS = ('seed', 'rule', 't', 'active_set', 'posterior', 'learned_h', 'learned_hdot',
           'exact_h', 'exact_hdot', 'raw_h', 'raw_hdot', 'nominal_h', 'nominal_hdot')


def score(learner, test) -> tuple:
    """(learned, exact reference, exact without guard) RMSE (n,) each; NaN rows if no model yet."""
    nan = np.full(learner.n_states, np.nan)
    if not learner.fitted:
        return nan, nan, nan
    learned = rmse(learner.model, *test)
    ref = learner.exact_reference()
    exact = rmse(ref, *test)
    return learned, exact, rmse(unguarded(ref), *test)


def run_once(seed: int, rule: str, duration: float, config_dir: Path, n_test: int = 500) -> list:
    """One closed-loop run: a row (COLUMNS without seed and rule) per checkpoint ≤ duration."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'   # in-process only: no crosstalk
    from blimp_learning.ros.graph import LockstepGraph

    with LockstepGraph(config_dir, None, seed, rule) as graph:
        sim, core = graph.sim, graph.learner.learner
        checkpoints = [c for c in FLIGHT_CHECKPOINTS if c <= duration] or [duration]
        rows, t0 = [], sim.sim.t
        while checkpoints:
            graph.spin_once()
            if sim.failed:   # non-finite physics: the sim holds its state, so time would stall here
                raise SystemExit(f'blimp experiment online: sim.yaml: {sim.failure}')
            if sim.sim.t - t0 >= checkpoints[0]:
                # The blimp as it is now: with a drifting lift, the dynamics of this moment.
                test = held_out_set(sim.sim.model, n_test, seed=10_000 + seed)
                nominal = nominal_rmse(core.config, *test)
                learned, exact, raw = score(core, test)
                rows.append((checkpoints.pop(0), len(core.active), len(core.posterior),
                             *learned, *exact, *raw, *nominal))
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
             'guard / nominal |', '|---|---|---|---|---|---|---|']
    for r in rules:
        for t in times:
            h, hd = (_ratio(rows, r, t, 'learned', 'nominal', o, seeds) for o in OUTPUTS)
            if not np.any(np.isfinite(h)):
                lines.append(f'| {r} | {t:.0f} | – | no model yet | | | |')
                continue
            ref = [np.nanmean(_ratio(rows, r, t, 'learned', 'exact', o, seeds)) for o in OUTPUTS]
            raw = [np.nanmean(_ratio(rows, r, t, 'raw', 'nominal', o, seeds)) for o in OUTPUTS]
            act, post = (np.nanmean(_column(rows, r, t, k, seeds)) for k in ('active_set', 'posterior'))
            lines.append(f'| {r} | {t:.0f} | {act:.0f} / {post:.0f} '
                         f'| {np.nanmean(h):.2f} ({np.nanmax(h):.2f}) '
                         f'| {np.nanmean(hd):.2f} ({np.nanmax(hd):.2f}) '
                         f'| {ref[0]:.2f}, {ref[1]:.2f} | {raw[0]:.2f}, {raw[1]:.2f} |')
    out = '\n'.join(lines)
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
        f'in brackets).\n\n{summary}\n\n![learning curve](learning_curve.png)\n')
    print(summary)
    return 0
