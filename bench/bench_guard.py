"""What the guard costs in flight time, and what each of its parts buys.

Flies the numpy closed loop as `blimp experiment settings` does (config/learner.yaml, the two
blimps of experiments.settings, 300 s) with the learner's guard (``OnlineLearner._apply_guard``)
and with parts of it removed:

* learner: the blocked cross-validation of the posterior (GUARD_FOLDS folds of the newest
  GUARD_WINDOW transitions), per output its own or the matched residual, whichever removes more
  squared error at its weight clip(β̂ − z·se, 0, 1);
* own: the same with every output's own residual (no matched residual);
* folds10: own, with 10 folds of 40 transitions instead of GUARD_FOLDS.

At 60, 120 and 300 s the published model and the exact all-data reference without the guard
(``OnlineLearner.exact_reference`` made ``unguarded``: the same hyperparameters conditioned exactly
on every transition flown so far, each output's own full residual) are scored against the
noise-free blimp of that moment on 500 held-out state-actions, as ratios to the nominal model's
RMSE. The reference belongs to the same flight, so learned/reference is what the guard costs on
that flight; the reference differs between rules because the published model steers the flight.

Run: .venv/bin/python bench/bench_guard.py [--seeds 20] [--out docs/results/settings/guard]
"""
import argparse
import csv
import sys
from contextlib import ExitStack
from pathlib import Path
from unittest import mock

import numpy as np

from blimp_learning.apps.experiments.settings import BLIMPS, flight_loop
from blimp_learning.evaluation.loop import flight_checkpoints, held_out_set, nominal_rmse, rmse
from blimp_learning.online import guard


def own_only(B0):
    """No matched residual: the identity in its place (the own residual wins every tie)."""
    return np.eye(B0.shape[0])


RULES = {'learner': {},
         'own': {'matched_residual': own_only},
         'folds10': {'matched_residual': own_only, 'GUARD_FOLDS': 10}}


def fly(seed: int, blimp: dict, duration: float, rule: str) -> list:
    """(t, learned h, ḣ, reference h, ḣ) per checkpoint, as ratios to the nominal model's RMSE."""
    with ExitStack() as stack:
        for name, value in RULES[rule].items():
            stack.enter_context(mock.patch.object(guard, name, value))
        loop = flight_loop(seed, blimp)
        config = loop.learner.config
        rows = []
        for t in flight_checkpoints(duration):
            loop.run(t - loop.sim.t)
            X, S1 = held_out_set(loop.sim.model, 500, seed=10_000 + seed)
            nominal = nominal_rmse(config, X, S1)
            if not loop.learner.fitted:
                rows.append((t, 1.0, 1.0, 1.0, 1.0))
                continue
            ref = guard.unguarded(loop.learner.exact_reference())
            rows.append((t, *(rmse(loop.learner.model, X, S1) / nominal), *(rmse(ref, X, S1) / nominal)))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--duration', type=float, default=300.0)
    parser.add_argument('--rules', nargs='+', default=list(RULES), choices=list(RULES))
    parser.add_argument('--out', default='docs/results/settings/guard')
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for blimp, constants in BLIMPS.items():
        for rule in args.rules:
            for seed in range(args.seeds):
                rows += [(blimp, rule, seed, *r) for r in fly(seed, constants, args.duration, rule)]
            print(f'{blimp} {rule}: done', flush=True)
    with open(out / 'runs.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['blimp', 'rule', 'seed', 't', 'h', 'hdot', 'ref_h', 'ref_hdot'])
        w.writerows(rows)
    data = np.array([r[3:] for r in rows], dtype=float)
    keys = [(r[0], r[1]) for r in rows]
    title = f'# The guard\'s price and its parts ({args.seeds} seeds, {args.duration:.0f} s)'
    lines = [title, '',
             'Mean over seeds of learned / nominal RMSE and of the exact all-data reference without the '
             'guard / nominal (same flight); "ḣ cost" is learned ḣ / reference ḣ (ratio of means). '
             'Rules: see bench/bench_guard.py.', '',
             '| blimp | rule | t [s] | h (max) | ḣ (max) | reference h, ḣ | ḣ cost |',
             '|---|---|---|---|---|---|---|']
    for blimp in BLIMPS:
        for rule in args.rules:
            for t in flight_checkpoints(args.duration):
                sel = np.array([k == (blimp, rule) for k in keys]) & (data[:, 0] == t)
                m, mx = data[sel].mean(axis=0), data[sel].max(axis=0)
                lines.append(f'| {blimp} | {rule} | {t:.0f} | {m[1]:.2f} ({mx[1]:.2f}) | '
                             f'{m[2]:.2f} ({mx[2]:.2f}) | {m[3]:.2f}, {m[4]:.2f} | {m[2] / m[4]:.2f} |')
    (out / 'summary.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
