"""What the guard costs, and two alternatives to its weight, in flight time.

Flies the numpy closed loop as `blimp experiment settings` does (config/learner.yaml, the two
blimps of experiments.settings, 300 s) with the learner's guard weight replaced by each rule:

* bound (the learner's ``guard_weight``): w = clip(β̂ − z·se, 0, 1) over the newest 400 pairs;
* recency: the same with the pairs weighted by 0.5^(age / 100 pairs), so the evidence of models
  long replaced counts less (weighted least squares; se from the effective sample size);
* double: min(β̂, 2(β̂ − z·se)) with the recency weights. The squared error of w·δ against the
  nominal model changes by w(w − 2β)·Σδ², so any w ≤ 2β improves on it: the same confidence of
  never being worse than nominal, a weight closer to the optimum β.

At 60, 120 and 300 s the published model and the exact all-data reference without the guard
(``OnlineLearner.exact_reference`` with every weight 1: the same hyperparameters conditioned
exactly on every transition flown so far) are scored against the noise-free blimp of that moment
on 500 held-out state-actions, as ratios to the nominal model's RMSE. The reference belongs to the
same flight, so learned/reference is what the guard costs on that flight; the reference differs
between rules because the published model steers the flight.

Run: .venv/bin/python bench/bench_guard.py [--seeds 8] [--out docs/results/settings/guard]
"""
import argparse
import csv
import sys
from pathlib import Path
from unittest import mock

import numpy as np

from blimp_learning import learner
from blimp_learning.experiments.settings import BLIMPS, flight_loop
from blimp_learning.loop import flight_checkpoints, held_out_set, nominal_rmse, rmse

HALF_LIFE = 100.0   # pairs (25 s of flight at 4 Hz)


def recency_weight(pairs, z: float = 1.0, double: bool = False) -> float:
    """The guard's weight from (δ, r) pairs, newest last, weighted by 0.5^(age / HALF_LIFE)."""
    if len(pairs) < learner.GUARD_MIN:
        return 0.0
    d, r = np.array(pairs, dtype=float).T
    lam = 0.5 ** (np.arange(d.size)[::-1] / HALF_LIFE)
    dd = float(np.sum(lam * d * d))
    if not dd > 0:
        return 0.0
    beta = float(np.sum(lam * d * r)) / dd
    n_eff = lam.sum() ** 2 / np.sum(lam ** 2)
    s2 = np.sum(lam * (r - beta * d) ** 2) / lam.sum() * n_eff / (n_eff - 1)
    se = float(np.sqrt(s2 * np.sum(lam ** 2 * d * d))) / dd
    w = min(beta, 2 * (beta - z * se)) if double else beta - z * se
    return float(np.clip(w, 0.0, 1.0))


RULES = {'bound': learner.guard_weight,
         'recency': recency_weight,
         'double': lambda pairs, z=1.0: recency_weight(pairs, z, double=True)}


def fly(seed: int, blimp: dict, duration: float, rule: str) -> list:
    """(t, learned h, ḣ, reference h, ḣ) per checkpoint, as ratios to the nominal model's RMSE."""
    with mock.patch.object(learner, 'guard_weight', RULES[rule]):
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
            ref = loop.learner.exact_reference()
            ref.gp_weight = np.ones_like(ref.gp_weight)
            rows.append((t, *(rmse(loop.learner.model, X, S1) / nominal), *(rmse(ref, X, S1) / nominal)))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=8)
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
    title = f'# The guard\'s price and two alternatives ({args.seeds} seeds, {args.duration:.0f} s)'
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
