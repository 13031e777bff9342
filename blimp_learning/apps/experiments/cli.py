"""`blimp experiment {blimp,cartpole,online}`: run the paper's experiments into a results folder.

blimp (Fig. 2) and cartpole (Fig. 3) are offline; each writes runs.csv (every seed × method ×
training-set size), rmse.png (mean ± std vs points, one panel per output; the paper's rows),
rmse_all.png (every row, large test set), points.png (the training points of one seed per
method) and summary.md. online (Fig. 4, through the ROS nodes) is
:mod:`blimp_learning.apps.experiments.online`, with its own options, imported only when asked for.
"""
import argparse
import importlib
import json
import sys
import time
from pathlib import Path

from . import blimp, cartpole
from .plots import plot_points, plot_rmse
from .report import summary
from .runner import read_points, read_rows, run_all

EXPERIMENTS = {'blimp': blimp, 'cartpole': cartpole}
ONLINE = 'blimp_learning.apps.experiments.online'
SETTINGS = 'blimp_learning.apps.experiments.settings'
RULES = 'blimp_learning.apps.experiments.rules'


class _LazyParser(argparse.ArgumentParser):
    """A subcommand parser whose options come from a module imported on first use (parse or help)."""

    def __init__(self, *args, module: str = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._module = module

    def _load(self):
        if self._module is not None:
            module, self._module = importlib.import_module(self._module), None
            module.add_arguments(self)

    def parse_known_args(self, args=None, namespace=None):
        self._load()
        return super().parse_known_args(args, namespace)

    def format_help(self):
        self._load()
        return super().format_help()


def _offline_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    budget = {'blimp': 56, 'cartpole': 48}[name]
    parser.add_argument('--seeds', type=int, default=None,
                        help='number of seeds, 0..N-1 (default 15; quick 2)')
    parser.add_argument('--first-seed', type=int, default=0,
                        help='run seeds first-seed .. first-seed + seeds - 1 (to split a run over processes: '
                        'concatenate the runs.csv files, then redraw with --report-only)')
    parser.add_argument('--budget', type=int, default=None,
                        help=f'training points at the end, initial ones included (default {budget})')
    parser.add_argument('--quick', action='store_true', help='a 1–2 minute smoke run')
    parser.add_argument('--out', type=Path, default=Path('results') / name, help='results folder (created)')
    parser.add_argument('--methods', default=None,
                        help='comma-separated method names (default: all; quick: the paper rows); '
                        + ', '.join(m.name for m in EXPERIMENTS[name].METHODS))
    parser.add_argument('--restarts', type=int, default=None,
                        help='seeded restarts per fit (default per experiment)')
    parser.add_argument('--report-only', action='store_true',
                        help='redraw the plots and summary from runs.csv, points.csv and run.json in --out')
    parser.add_argument('--max-iter', type=int, default=None,
                        help='L-BFGS-B iterations per start (default per experiment)')
    parser.add_argument('--length-floor', type=float, default=None,
                        help="GP length scales ≥ this fraction of each box side (default 0: the GP's own)")
    parser.add_argument('--refit-every', type=int, default=None,
                        help='refit after this many added points (replaces the default schedule)')
    parser.add_argument('--refit-at', default=None,
                        help='comma-separated training-set sizes to refit at instead (e.g. 8,16,32)')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Subcommands of `blimp experiment`: blimp, cartpole (offline, shared options) and online."""
    sub = parser.add_subparsers(dest='name', metavar='EXPERIMENT', parser_class=_LazyParser)
    sub.required = True
    sub.add_parser('blimp', help='Fig. 2: simulated blimp, information gain vs random vs independent GPs')
    sub.add_parser('cartpole', help='Fig. 3: cart-pole, information gain vs an equally spaced grid')
    for name in EXPERIMENTS:
        _offline_arguments(sub.choices[name], name)
    sub.add_parser('online', module=ONLINE,
                   help='Fig. 4: online learning through the closed loop (ROS nodes)')
    sub.add_parser('settings', module=SETTINGS,
                   help='learner settings compared in flight time on two blimps (numpy loop, no ROS)')
    sub.add_parser('rules', module=RULES,
                   help='offline selection rules vs random points on three systems (the default rule)')


def _run_online(args: argparse.Namespace) -> int:
    """The online experiment; a bad config folder is one line on stderr and exit 1."""
    from blimp_learning.params.params_file import ParamsFileError
    from blimp_learning.ros.parameters import ConfigError
    from blimp_sim.model import ModelError
    try:
        return importlib.import_module(ONLINE).run(args)
    except (ConfigError, ParamsFileError, ModelError, OSError) as exc:
        print(f'blimp experiment online: {exc}', file=sys.stderr)
        return 1


def run(args: argparse.Namespace) -> int:
    """Run the experiment (or, with --report-only, redraw its report from the files); 0 on success."""
    if args.name == 'online':
        return _run_online(args)
    if args.name == 'settings':
        return importlib.import_module(SETTINGS).run(args)
    if args.name == 'rules':
        return importlib.import_module(RULES).run(args)
    exp = EXPERIMENTS[args.name]
    out = Path(args.out)
    meta_path = out / 'run.json'
    if args.report_only:
        if not (out / 'runs.csv').exists() or not meta_path.exists():
            raise SystemExit(f'blimp experiment: --report-only needs {out}/runs.csv and {meta_path}')
        meta = json.loads(meta_path.read_text())
    else:
        meta = {'quick': args.quick, 'budget': args.budget, 'restarts': args.restarts,
                'max_iter': args.max_iter, 'length_floor': args.length_floor,
                'refit_every': args.refit_every,
                'refit_at': args.refit_at, 'methods': args.methods,
                'seeds': args.seeds, 'first_seed': args.first_seed}
    setup = exp.setup(quick=meta['quick'])
    if meta['budget'] is not None:
        setup.budget = int(meta['budget'])
    if meta['restarts'] is not None:
        setup.restarts = meta['restarts']
    if meta['max_iter'] is not None:
        setup.max_iter = meta['max_iter']
    if meta.get('length_floor') is not None:
        setup.length_floor = meta['length_floor']
    if meta.get('refit_every') is not None:      # a cadence replaces the default schedule
        setup.refit_every, setup.refit_at = meta['refit_every'], None
    if meta.get('refit_at'):
        setup.refit_at = tuple(int(n) for n in meta['refit_at'].split(','))
    by_name = {m.name: m for m in exp.METHODS}
    default = exp.QUICK if meta['quick'] else exp.FULL
    wanted = meta['methods'].split(',') if meta['methods'] else list(default)
    unknown = [w for w in wanted if w not in by_name]
    if unknown:
        raise SystemExit(f'blimp experiment: unknown methods {unknown}; choose from {list(by_name)}')
    methods = [by_name[w] for w in wanted]
    n_seeds = meta['seeds'] if meta['seeds'] is not None else (2 if meta['quick'] else 15)
    if n_seeds < 1 or setup.budget <= setup.n_init:
        raise SystemExit(f'blimp experiment: need at least one seed and a budget above the {setup.n_init} '
                         f'initial points, got {n_seeds} seeds, budget {setup.budget}')
    out.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        rows, kept = read_rows(out / 'runs.csv'), read_points(out / 'points.csv')
        n_seeds = len({r['seed'] for r in rows})
    else:
        t0 = time.perf_counter()
        first = meta['first_seed']
        rows, kept = run_all(setup, methods, list(range(first, first + n_seeds)), out / 'runs.csv',
                             points_path=out / 'points.csv')
        meta['elapsed_min'] = round((time.perf_counter() - t0) / 60, 1)
        meta_path.write_text(json.dumps(meta, indent=1) + '\n')
    tests = list(setup.tests)
    main = [m for m in methods if m.name in exp.MAIN]
    plot_rmse(rows, out / 'rmse.png', tests, setup.output_names, setup.output_units, main,
              title=f'{args.name}: mean RMSE ± std over {n_seeds} seeds')
    big = [tests[-1]]
    plot_rmse(rows, out / 'rmse_all.png', big, setup.output_names, setup.output_units, methods,
              title=f'{args.name}: every row, mean RMSE over {n_seeds} seeds, {tests[-1]}', errorbars=False,
              x_from=2 * setup.n_init)
    plot_points(kept, setup.n_init, out / 'points.png', setup.sim.box.names, exp.PLOT_DIMS, methods,
                title=f'{args.name}: training points, seed 0 (squares: initial, asterisks: selected)')
    refits = (f'every {setup.refit_every} added points' if setup.refit_at is None
              else f'when the training set reaches {", ".join(map(str, setup.refit_at))} points')
    header = (f'# {args.name}: offline experiment ({"quick smoke run" if meta["quick"] else "full run"})\n\n'
              f'{exp.__doc__.strip()}\n\n'
              f'Settings: {setup.n_init} initial points, budget {setup.budget}, {setup.n_candidates} uniform '
              f'candidates per seed, hyperparameters refit {refits} (else conditioned with them held), '
              f'{setup.restarts} seeded '
              f'restarts, max_iter {setup.max_iter}, MI/ALC reference set {setup.ref_size}, noise floor '
              f'{list(setup.noise_floor)}'
              + (f', length floor {setup.length_floor} of each box side' if setup.length_floor else '')
              + f'. Wall time {meta.get("elapsed_min", "?")} min'
              + (f' ({meta["processes"]} processes over the seeds, niced, on a shared 2-core machine).'
                 if meta.get('processes', 1) > 1 else '.'))
    text, best = summary(rows, tests, setup.output_names, setup.output_units, methods, exp.PAIRS,
                         exp.REFERENCE, header=header, default_group=exp.DEFAULT_GROUP)
    if best is not None:
        text += (f'\nFewest points to the reference error among {", ".join(exp.DEFAULT_GROUP)}: '
                 f'**{best}** (ties broken by the count with medians, then by the final error relative to '
                 'the reference).\n')
    text += ('\n## Figures\n\n![mean RMSE ± std vs training points, the paper\'s rows](rmse.png)\n\n'
             '![every row, mean RMSE on the large test set](rmse_all.png)\n\n'
             '![training points of seed 0 per method](points.png)\n')
    (out / 'summary.md').write_text(text)
    print(f'[{args.name}] wrote {out}/runs.csv, points.csv, run.json, rmse.png, rmse_all.png, points.png, '
          'summary.md', file=sys.stderr)
    return 0
