"""`blimp experiment rules`: every offline selection rule against random points on several systems.

The default of ``select(rule=None)`` is chosen here, across systems rather than on one: the
paper-preset blimp (Fig. 2's setup), the paper's cart-pole (Fig. 3's) and a held-out heave model
none of the defaults were chosen on (the realistic preset with ``settings.HELD_OUT``: other mass,
thrust, drag, lift, reverse thrust and motor lag; offline its lift does not drift, and the motor
starts each transition settled at the asked thrust). Every rule of
``select`` runs Algorithm 1 (the ActiveLearner over a uniform pool, as blimp and cartpole do),
with the DynamicsModel's default Δ outputs, on the same initial points, pool and 500-point test set
per seed. At fixed training-set sizes each rule's RMSE per output is compared with random points
of the same seed: median ratio, wins and the two-sided Wilcoxon signed-rank p.

The chosen rule is one never significantly worse than random (p < 0.05) in any system, output and
size, with the lowest mean log ratio (outputs averaged within a system, then systems averaged);
if no rule qualifies, the one with the fewest significant losses, then that mean.
"""
import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np

from blimp_learning.active import RULES
from blimp_learning.gp.dynamics_model import DEFAULT_OUTPUT
from blimp_sim.heave import BlimpHeave

from . import blimp, cartpole
from .report import paired
from .runner import Method, Setup, run_method, seed_data

REFERENCE = 'random'
SIZES = (20, 40)           # training-set sizes compared, besides each system's final budget
TEST = 'test500'
ALPHA = 0.05
COLUMNS = ('system', 'rule', 'seed', 'n_points', 'output', 'rmse')


def _held_out_changes() -> dict:
    from .settings import HELD_OUT  # the online settings experiment's judging blimp
    return dict(HELD_OUT)


def _held_out(quick: bool) -> Setup:
    sim = BlimpHeave.realistic(**_held_out_changes())
    s = blimp.setup(quick)
    s.name, s.sim, s.noise_floor = 'held-out', sim, list(sim.process_noise_std)
    return s


def systems(quick: bool = False) -> Dict[str, Setup]:
    """{name: Setup} of the compared systems, each with only the large test set."""
    out = {'blimp': blimp.setup(quick), 'cartpole': cartpole.setup(quick), 'held-out': _held_out(quick)}
    for s in out.values():
        s.tests = {TEST: 100 if quick else 500}
        if quick:
            s.budget, s.n_candidates, s.max_iter, s.ref_size = s.n_init + 4, 60, 10, 20
    return out


def sizes(setup: Setup) -> List[int]:
    """Training-set sizes compared on one system: SIZES below its budget, and the budget."""
    return sorted({n for n in SIZES if setup.n_init < n < setup.budget} | {setup.budget})


def run_seed(name: str, setup: Setup, rules: Sequence[str], seed: int) -> List[dict]:
    """Every rule on one seed of one system: long rows at the compared sizes."""
    data = seed_data(setup, seed)
    keep = set(sizes(setup))
    rows = []
    for i, rule in enumerate(rules):
        method = Method(rule, rule, output=DEFAULT_OUTPUT)
        for r in run_method(setup, method, seed, data, i)[0]:
            if r['n_points'] in keep:
                rows += [{'system': name, 'rule': rule, 'seed': seed, 'n_points': r['n_points'], 'output': o,
                          'rmse': r[f'rmse_{TEST}_{o}']} for o in setup.output_names]
    return rows


def read_runs(path) -> List[dict]:
    """runs.csv rows with their numbers converted."""
    with open(path, newline='') as fh:
        return [{**r, 'seed': int(r['seed']), 'n_points': int(r['n_points']), 'rmse': float(r['rmse'])}
                for r in csv.DictReader(fh)]


def compare(rows: List[dict]) -> List[dict]:
    """Per (system, n_points, output, rule ≠ random): median ratio to random, p, wins, seeds, mean RMSE."""
    err: Dict[tuple, Dict[int, float]] = {}
    for r in rows:
        err.setdefault((r['system'], r['n_points'], r['output'], r['rule']), {})[r['seed']] = r['rmse']
    out = []
    for (system, n, output, rule), a in err.items():
        b = err.get((system, n, output, REFERENCE))
        if rule == REFERENCE or b is None:
            continue
        ratio, p, _, wins, k = paired(a, b)
        out.append({'system': system, 'n_points': n, 'output': output, 'rule': rule, 'ratio': ratio, 'p': p,
                    'wins': wins, 'seeds': k, 'mean': float(np.mean(list(a.values()))),
                    'mean_random': float(np.mean(list(b.values())))})
    return out


def score(cells: List[dict]) -> Dict[str, dict]:
    """Per rule: significant losses and wins against random, and the mean log ratio.

    The mean log ratio averages a system's outputs and sizes first, then the systems, so a
    system with more outputs (the cart-pole's four) weighs as much as one with two.
    """
    out = {}
    for rule in sorted({c['rule'] for c in cells}):
        mine = [c for c in cells if c['rule'] == rule]
        sig = [c for c in mine if np.isfinite(c['p']) and c['p'] < ALPHA]
        per_system = {s: np.mean([np.log(c['ratio']) for c in mine if c['system'] == s])
                      for s in sorted({c['system'] for c in mine})}
        out[rule] = {'losses': sum(c['ratio'] > 1 for c in sig), 'wins': sum(c['ratio'] < 1 for c in sig),
                     'cells': len(mine), 'per_system': {s: float(np.exp(v)) for s, v in per_system.items()},
                     'mean_ratio': float(np.exp(np.mean(list(per_system.values()))))}
    return out


def choose(scores: Dict[str, dict]) -> str:
    """The rule with the fewest significant losses to random (ideally none), then the lowest mean ratio."""
    return min(scores, key=lambda r: (scores[r]['losses'], scores[r]['mean_ratio']))


def _p(p: float) -> str:
    return f'{p:.2g}' if np.isfinite(p) else '—'


def summary(rows: List[dict], setups: Dict[str, Setup], header: str) -> Tuple[str, str]:
    """(markdown: the choice, the scores per rule, every comparison per system; the chosen rule)."""
    cells = compare(rows)
    scores = score(cells)
    best = choose(scores)
    names = sorted(scores, key=lambda r: (scores[r]['losses'], scores[r]['mean_ratio']))
    present = [s for s in setups if any(c['system'] == s for c in cells)]
    n_seeds = {s: len({r['seed'] for r in rows if r['system'] == s}) for s in present}
    lines = [header, '', 'Seeds per system: ' + ', '.join(f'{s} {n_seeds[s]}' for s in present)
             + f'. Smallest possible Wilcoxon p with {min(n_seeds.values())} seeds: '
             f'{2 * 0.5 ** min(n_seeds.values()):.2g}.', '',
             '## Choice', '',
             f'Ranked by significant losses to random (p < {ALPHA}, any system, output and size), then by '
             'the mean ratio to random (geometric mean over the outputs and sizes of a system, then over the '
             'systems). Significant wins are counted for information.', '',
             '| rule | significant losses | significant wins | cells | ' + ' | '.join(present)
             + ' | mean ratio |', '|---|---|---|---|' + '---|' * (len(present) + 1)]
    for r in names:
        sc = scores[r]
        lines.append(f'| {r} | {sc["losses"]} | {sc["wins"]} | {sc["cells"]} | '
                     + ' | '.join(f'{sc["per_system"].get(s, float("nan")):.3f}' for s in present)
                     + f' | {sc["mean_ratio"]:.3f} |')
    qualifies = scores[best]['losses'] == 0
    lines += ['', f'Chosen: **{best}** ('
              + ('never significantly worse than random' if qualifies
                 else 'no rule is never significantly worse than random; this one loses least')
              + (f', mean ratio {scores[best]["mean_ratio"]:.3f}).' if scores[best]['mean_ratio'] < 1
                 else f', but its mean ratio {scores[best]["mean_ratio"]:.3f} is not below random\'s 1).')]
    for s in present:
        st = setups[s]
        units = dict(zip(st.output_names, st.output_units, strict=True))
        lines += ['', f'## {s}', '',
                  'ratio = median over seeds of RMSE(rule) / RMSE(random); wins = seeds where the rule is '
                  f'lower; p = two-sided Wilcoxon signed-rank. Mean RMSE of random in brackets '
                  f'({", ".join(f"{o} [{u}]" for o, u in units.items())}).', '',
                  '| points | output | ' + ' | '.join(names) + ' |', '|---|---|' + '---|' * len(names)]
        for n in sorted({c['n_points'] for c in cells if c['system'] == s}):
            for o in st.output_names:
                by_rule = {c['rule']: c for c in cells
                           if (c['system'], c['n_points'], c['output']) == (s, n, o)}
                if not by_rule:
                    continue
                ref = next(iter(by_rule.values()))['mean_random']
                cell = [f'{by_rule[r]["ratio"]:.2f} ({by_rule[r]["wins"]}/{by_rule[r]["seeds"]}, '
                        f'p {_p(by_rule[r]["p"])})' if r in by_rule else '—' for r in names]
                lines.append(f'| {n} | {o} ({ref:.3g}) | ' + ' | '.join(cell) + ' |')
    return '\n'.join(lines) + '\n', best


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `blimp experiment rules`."""
    parser.add_argument('--seeds', type=int, default=20,
                        help='seeds per system (default 20: the committed run)')
    parser.add_argument('--first-seed', type=int, default=100,
                        help='the first seed (default 100: not the seeds 0–14 the blimp experiment chose on)')
    parser.add_argument('--systems', nargs='+', default=['blimp', 'cartpole', 'held-out'],
                        choices=['blimp', 'cartpole', 'held-out'])
    parser.add_argument('--rules', nargs='+', default=list(RULES), choices=list(RULES))
    parser.add_argument('--quick', action='store_true', help='a smoke run of seconds (tiny pools and fits)')
    parser.add_argument('--out', type=Path, default=Path('results') / 'offline_rules')
    parser.add_argument('--report-only', action='store_true',
                        help='rewrite summary.md and the plot from runs.csv and run.json')


def run(args) -> int:
    """Run the seeds (seed-major, so a stopped run has the same seeds on every system), then report."""
    out = Path(args.out)
    runs, meta_path = out / 'runs.csv', out / 'run.json'
    if args.report_only:
        if not runs.exists() or not meta_path.exists():
            raise SystemExit(f'blimp experiment rules: --report-only needs {runs} and {meta_path}')
        meta = json.loads(meta_path.read_text())
    else:
        meta = {'seeds': args.seeds, 'first_seed': args.first_seed, 'quick': args.quick,
                'systems': args.systems, 'rules': args.rules}
    if REFERENCE not in meta['rules']:
        raise SystemExit(f'blimp experiment rules: --rules must include {REFERENCE!r}, the reference')
    setups = {name: s for name, s in systems(meta['quick']).items() if name in meta['systems']}
    out.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        rows = read_runs(runs)
    else:
        rows, t0 = [], time.perf_counter()
        meta_path.write_text(json.dumps(meta, indent=1) + '\n')     # a stopped run can still be reported
        with open(runs, 'w', newline='') as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            for seed in range(meta['first_seed'], meta['first_seed'] + meta['seeds']):
                for name, setup in setups.items():
                    t1 = time.perf_counter()
                    new = run_seed(name, setup, meta['rules'], seed)
                    writer.writerows(new)
                    fh.flush()
                    rows += new
                    print(f'[rules] {name} seed {seed} in {time.perf_counter() - t1:.0f} s '
                          f'(total {(time.perf_counter() - t0) / 60:.1f} min)', file=sys.stderr, flush=True)
        meta['elapsed_min'] = round((time.perf_counter() - t0) / 60, 1)
        meta_path.write_text(json.dumps(meta, indent=1) + '\n')
    desc = '; '.join(f'{n}: {s.n_init} initial points, budget {s.budget}, {s.n_candidates} candidates, '
                     f'refit every {s.refit_every}, {s.restarts} restarts, max_iter {s.max_iter}, '
                     f'MI/ALC reference {s.ref_size}, noise floor {list(s.noise_floor)}'
                     for n, s in setups.items())
    command = (f'blimp experiment rules --seeds {meta["seeds"]} --first-seed {meta["first_seed"]}'
               + (' --quick' if meta['quick'] else ''))
    kind = 'quick smoke run' if meta['quick'] else 'full run'
    held_out = (f' Held-out blimp: the realistic preset with {_held_out_changes()}.'
                if 'held-out' in setups else '')
    header = (f'# Offline selection rules across systems ({kind})\n\n'
              f'{__doc__.split(chr(10), 1)[1].strip()}\n\n'
              f'Command: `{command}`. Model outputs: {DEFAULT_OUTPUT}. Settings: {desc}. '
              f'Wall time {meta.get("elapsed_min", "?")} min, one process.{held_out}')
    text, best = summary(rows, setups, header)
    from .plots import plot_rule_ratios
    plot_rule_ratios(compare(rows), out / 'ratios.png', list(setups))
    text += '\n![ratio to random per system, output and size](ratios.png)\n'
    (out / 'summary.md').write_text(text)
    print(f'[rules] chosen: {best}; wrote {runs}, {meta_path}, {out / "summary.md"}, {out / "ratios.png"}',
          file=sys.stderr)
    return 0
