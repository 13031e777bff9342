"""The paper's online experiment (Fig. 4) in simulation, through the real nodes.

For each seed and each rule, the demo graph — sim (lockstep, /clock), learner, LQR controller —
runs in one process over DDS, the controller reaching each target (nothing is teleported).
After every learner cycle the learner's model is scored on a held-out set of the simulated
blimp's box against the noise-free simulator. Output: a CSV of every (seed, rule, active-set
size) row, a PNG of mean RMSE ± std against active-set size, and a markdown summary with a
paired test at the largest active-set size every run reached.
"""
import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

from blimp_learning.demo import CONFIG, build_graph
from blimp_learning.loop import held_out_set, rmse

OUTPUTS = ('h', 'hdot')


def run_once(seed: int, rule: str, duration: float, config_dir: Path, n_test: int = 500):
    """One closed-loop run: its rows and the nominal prior model's RMSE on the same test set.

    A row is (active-set size, t, rmse_h, rmse_hdot, reached, abandoned).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = build_graph(context, config_dir, None, seed, rule)
    try:
        for node in nodes:
            executor.add_node(node)
        sim, learner = nodes[0], nodes[1]
        test = held_out_set(sim.sim.model, n_test, seed=10_000 + seed)
        X, S1 = test
        ns = learner.learner.n_states
        prior_err = np.sqrt(np.mean((learner.learner.config.nominal(X[:, :ns], X[:, ns:]) - S1) ** 2, axis=0))
        rows, seen_cycles = [], 0
        while sim.sim.t < duration:
            executor.spin_once(timeout_sec=0.05)
            if learner.cycles != seen_cycles:
                seen_cycles = learner.cycles
                n = len(learner.learner.active)
                if learner.learner.fitted and (not rows or rows[-1][0] != n):
                    err = rmse(learner.learner.model, *test)
                    c = learner.learner.counts
                    rows.append((n, sim.sim.t, *err, c['reached'], c['abandoned']))
        return rows, prior_err
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


def _at(run_rows: list, n: int):
    """The run's (rmse_h, rmse_hdot) at the largest active-set size ≤ n, or None."""
    before = [row for row in run_rows if row[2] <= n]
    return np.array(before[-1][4:6]) if before else None


def summarise(rows: list, rules: list, seeds: list) -> str:
    """Markdown: mean ± std of each rule's RMSE at common active-set sizes, and a paired test."""
    from scipy.stats import wilcoxon
    runs = {(r, s): [row for row in rows if row[0] == s and row[1] == r] for r in rules for s in seeds}
    n_common = min(run[-1][2] for run in runs.values() if run)
    sizes = sorted({n for n in (5, 10, 20, 30, 40, 60, 80, 100, 120) if n < n_common} | {n_common})
    lines = ['| rule | active set | RMSE h [mm] | RMSE ḣ [mm/s] |', '|---|---|---|---|']
    final = {}
    for r in rules:
        for n in sizes:
            vals = np.array([v for v in (_at(runs[r, s], n) for s in seeds) if v is not None])
            if len(vals):
                m, sd = vals.mean(axis=0) * 1e3, vals.std(axis=0) * 1e3
                lines.append(f'| {r} | {n} | {m[0]:.2f} ± {sd[0]:.2f} | {m[1]:.2f} ± {sd[1]:.2f} |')
        final[r] = np.array([_at(runs[r, s], n_common) for s in seeds])
    lines += ['', '| rule | final active set | targets reached | abandoned (closest transition taken) |',
              '|---|---|---|---|']
    for r in rules:
        last = np.array([runs[r, s][-1][2:] for s in seeds if runs[r, s]], dtype=float)
        lines.append(f'| {r} | {last[:, 0].mean():.1f} | {last[:, 4].mean():.1f} | {last[:, 5].mean():.1f} |')
    out = '\n'.join(lines)
    base = 'random' if 'random' in rules else rules[-1]
    for r in rules:
        if r == base:
            continue
        a, b = final[r], final[base]
        out += f'\n\nPaired over {len(seeds)} seeds at {n_common} points ({r} vs {base}):\n'
        for j, name in enumerate(OUTPUTS):
            wins = int(np.sum(a[:, j] < b[:, j]))
            p = wilcoxon(a[:, j], b[:, j]).pvalue if len(seeds) > 1 and np.any(a[:, j] != b[:, j]) else 1.0
            out += (f'- {name}: ratio of means {a[:, j].mean() / b[:, j].mean():.2f}, '
                    f'{r} better in {wins}/{len(seeds)} seeds, Wilcoxon p = {p:.3f}\n')
    return out


def plot(rows: list, rules: list, path: Path, prior=None) -> None:
    """Mean RMSE ± std against active-set size, one panel per output (Fig. 4 layout)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for r in rules:
        sizes = sorted({row[2] for row in rows if row[1] == r})
        for j, ax in enumerate(axes):
            per = [[row[4 + j] for row in rows if row[1] == r and row[2] == n] for n in sizes]
            keep = [k for k, p in enumerate(per) if len(p) >= 3]
            mean = np.array([np.mean(per[k]) for k in keep])
            sd = np.array([np.std(per[k]) for k in keep])
            x = np.array(sizes)[keep]
            ax.plot(x, mean * 1e3, label=r)
            ax.fill_between(x, (mean - sd) * 1e3, (mean + sd) * 1e3, alpha=0.2)
    if prior is not None:
        for j, ax in enumerate(axes):
            ax.axhline(prior[j] * 1e3, color='k', ls='--', lw=1, label='nominal prior alone')
    for ax, name in zip(axes, ('RMSE of next $h$ [mm]', r'RMSE of next $\dot h$ [mm/s]'), strict=True):
        ax.set_xlabel('active-set size')
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle('online learning through the closed loop (simulated realistic blimp)')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `blimp experiment online`."""
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--first-seed', type=int, default=0, help='seeds first-seed … first-seed + seeds − 1')
    parser.add_argument('--rules', nargs='+', default=['default', 'random'])
    parser.add_argument('--duration', type=float, default=400.0, help='simulated seconds per run')
    parser.add_argument('--quick', action='store_true', help='2 seeds, 60 s: a smoke run')
    parser.add_argument('--config-dir', default=str(CONFIG))
    parser.add_argument('--out', default='results/online')


def run(args) -> int:
    """Run every (seed, rule), write CSV, PNG and summary.md under --out."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'   # in-process only: no crosstalk
    seeds = list(range(args.first_seed, args.first_seed + (2 if args.quick else args.seeds)))
    duration = 60.0 if args.quick else args.duration
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, priors = [], []
    for s in seeds:
        for r in args.rules:
            t0 = time.monotonic()
            got, prior_err = run_once(s, r, duration, Path(args.config_dir))
            priors.append(prior_err)
            rows += [(s, r, *row) for row in got]
            last = got[-1] if got else (0, 0, np.nan, np.nan, 0, 0)
            print(f'seed {s} {r:8s}: {last[0]} points, RMSE h {last[2] * 1e3:.2f} mm, ḣ {last[3] * 1e3:.2f} '
                  f'mm/s, reached {last[4]}, abandoned {last[5]} ({time.monotonic() - t0:.0f} s wall)',
                  file=sys.stderr)
    with open(out / 'runs.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['seed', 'rule', 'active_set', 't', 'rmse_h', 'rmse_hdot', 'reached', 'abandoned'])
        w.writerows(rows)
    prior = np.mean(priors, axis=0)
    plot(rows, args.rules, out / 'learning_curve.png', prior)
    summary = summarise(rows, args.rules, seeds)
    summary += (f'\nThe nominal prior model alone (s\' = A0 s + B0 a of config/learner.yaml, the GP\'s '
                f'prior mean): RMSE h {prior[0] * 1e3:.2f} mm, ḣ {prior[1] * 1e3:.2f} mm/s.\n')
    (out / 'summary.md').write_text(
        f'# Online learning through the closed loop\n\n{len(seeds)} seeds, {duration:.0f} simulated s per '
        f'run, realistic blimp preset (config/sim.yaml), learner config/learner.yaml, RMSE of the '
        f'learned s\' on {500} held-out state-actions against the noise-free simulator.\n\n'
        f'{summary}\n\n![learning curve](learning_curve.png)\n')
    print(summary)
    return 0
