"""`blimp eval BAG`: learning curve and tracking report of a recorded run, offline (no ROS).

Re-runs the learner on the bag's transitions (``rerun.rerun``), checks that it reproduces
the recorded targets, prints the learning curve (RMSE of the next state at each active-set
size, on the run's held-out transitions and against the noise-free sim), the controller's
tracking and the flight's figures (``bag.flight``: ``blimp demo``'s ``flight:`` line), says
whether a loop topic had more than one publisher (``provenance``), and writes ``<bag>_eval.csv``
and ``<bag>_eval.png`` beside the bag (or in ``--out``). Bad input: one line on stderr, exit 1.
A loop recorded in a namespace is read with the /diagnostics statuses of that namespace's nodes
only (``reader.loop_view``; the report counts those left out).
"""
import csv
import logging
import sys
import time
from pathlib import Path

import numpy as np

from blimp_learning.bag import inference, rerun, tracking
from blimp_learning.bag.flight import recorded_flight
from blimp_learning.bag.provenance import provenance
from blimp_learning.bag.reader import BagError, loop_view, open_bag, read_run
from blimp_learning.bag.settings import (
    EvalError,
    learner_counts,
    load_settings,
    recorded_config,
    recorded_controller_config,
    recorded_sim_model,
    sim_model_from_yaml,
)
from blimp_learning.contract import COMMAND, STATE, hardware_id
from blimp_learning.evaluation.plots import HEAVE_OUTPUTS, learning_curve
from blimp_learning.online.config import RULES
from blimp_learning.share import config_dir, samples_dir

CONFIG = config_dir()
PROG = 'blimp eval'
RECORDED_SIM = 'the sim settings recorded in the bag'


def add_arguments(parser) -> None:
    """Arguments of `blimp eval`."""
    parser.add_argument('bag', help=f'bag directory (or its .mcap file); samples in {samples_dir()}')
    parser.add_argument('--out', default=None, metavar='DIR',
                        help='folder for the CSV and PNG (default: beside the bag)')
    parser.add_argument('--learner-config', default=None, metavar='YAML',
                        help='learner params file the run used (default: the settings the learner '
                             'recorded in /diagnostics, else config/learner.yaml)')
    parser.add_argument('--controller-config', default=None, metavar='YAML',
                        help='controller params file, for the tracking tolerance (default: the settings '
                             'the controller recorded in /diagnostics, else config/controller.yaml)')
    parser.add_argument('--sim-config', default=None, metavar='YAML',
                        help='sim params file for the noise-free comparison (default: the '
                             'settings the sim recorded in /diagnostics, else config/sim.yaml if '
                             'the bag ran on sim time)')
    parser.add_argument('--no-sim', action='store_true', help='skip the comparison with the sim')
    parser.add_argument('--rule', default=None, choices=RULES,
                        help='selection rule of the run (default: inferred from the recorded targets)')
    parser.add_argument('--seed', type=int, default=None,
                        help="learner seed of the run (default: the config's, or the one that "
                             'draws the first recorded target)')
    parser.add_argument('--allow-truncated', action='store_true',
                        help='evaluate the readable part of a bag whose recorder did not close it')
    parser.add_argument('--check', action='store_true',
                        help='exit 3 unless every recorded target is reproduced')
    parser.add_argument('--no-plot', action='store_true', help='write no PNG')


def _fail(message: str) -> int:
    print(f'{PROG}: {message}', file=sys.stderr)
    return 1


def run(args) -> int:
    """Evaluate the bag; 0 on success, 1 with a one-line message on bad input."""
    wall0 = time.monotonic()
    reader_log = logging.getLogger('blimp_learning.bag.scan')
    disabled, reader_log.disabled = reader_log.disabled, True   # the recovery note is ours to print
    try:
        bag = loop_view(open_bag(args.bag))
        if bag.recovery and not args.allow_truncated:
            return _fail(f'{bag.recovery} (the bag is truncated; --allow-truncated evaluates that part)')
        run_ = read_run(bag, require=(STATE, COMMAND))
    except BagError as exc:
        return _fail(str(exc))
    finally:
        reader_log.disabled = disabled
    try:
        report = evaluate(bag, run_, args)
    except EvalError as exc:
        return _fail(str(exc))
    print_report(report, sys.stdout)
    out = Path(args.out) if args.out else bag.path.parent
    stem = (bag.path.stem if bag.path.is_file() else bag.path.name) + '_eval'
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = [write_csv(out / f'{stem}.csv', report)]
        if not args.no_plot and report['rep'].curve:
            written.append(plot(out / f'{stem}.png', report))
    except OSError as exc:
        return _fail(f'{out}: cannot write results ({exc.strerror})')
    print(f'wrote {", ".join(str(p) for p in written)} ({time.monotonic() - wall0:.1f} s)')
    rep = report['rep']
    if args.check and not rep.complete:
        print(f'{PROG}: {rep.matched} of {rep.compared} recorded targets reproduced', file=sys.stderr)
        return 3
    return 0


def evaluate(bag, run_, args) -> dict:
    """All the numbers of the report, as a dict (``rep``: the rerun.Reproduction)."""
    # The learner's settings as the run recorded them (its /diagnostics), else the params file.
    recorded = None if args.learner_config else recorded_config(run_)
    learner_yaml = args.learner_config or CONFIG / 'learner.yaml'
    # Likewise the controller's (its tracking tolerance), else the params file, named in the report.
    recorded_controller = None if args.controller_config else recorded_controller_config(run_)
    controller_yaml = args.controller_config or CONFIG / 'controller.yaml'
    settings = load_settings(learner_yaml, controller_yaml, args.rule, args.seed, recorded,
                             recorded_controller)
    tr = rerun.rebuild_transitions(bag, run_, settings)
    if not len(tr):
        raise EvalError(f'{bag.path}: no usable transitions (pairing rejected {tr.rejected or "all"})')
    cycles = rerun.recorded_cycles(bag)
    cycles_from = 'learner diagnostics'
    if not cycles:
        cycles = rerun.periodic_cycles(tr, settings.retrain_period, float(tr.closed_at[-1]))
        cycles_from = f'every retrain_period ({settings.retrain_period} s)'
    # The sim's physics: given, else as the sim recorded them in /diagnostics, else config/sim.yaml.
    sim_path, sim_test = None, None
    recorded_sim = None if args.sim_config or args.no_sim else recorded_sim_model(run_)
    if recorded_sim is not None:
        sim_path, sim_test = RECORDED_SIM, rerun.sim_test_set(recorded_sim)
    elif not args.no_sim and (args.sim_config or rerun.came_from_sim(bag)):
        sim_path = Path(args.sim_config) if args.sim_config else CONFIG / 'sim.yaml'
        if args.sim_config or sim_path.is_file():
            sim_test = rerun.sim_test_set(sim_model_from_yaml(sim_path))
        else:
            sim_path = None
    # Rule and seed: given, else as the learner reported them in /diagnostics, else inferred
    # from the recorded targets (the config's first).
    seed_note = 'given' if args.seed is not None else 'config'
    if args.seed is None and recorded is not None:
        seed_note = 'recorded'
    elif args.seed is None:
        seed = inference.infer_seed(settings, run_)
        if seed is not None and seed != settings.learner.seed:
            settings.learner.seed, seed_note = seed, 'inferred from the first target'
    recorded_rule = args.rule is None and recorded is not None
    configured = settings.learner.rule
    infer = args.rule is None and not recorded_rule and len(run_.targets.t) > 0
    # Inferring, the configured rule goes first and every re-run stops at its first target
    # that differs from the recorded one; the rule that reproduces them all ran in full.
    rule, rep = inference.infer_rule(tr, cycles, settings, run_, sim_test=sim_test,
                              rules=[configured] + ([r for r in RULES if r != configured] if infer else []))
    rule_note = 'given' if args.rule else 'recorded' if recorded_rule else 'config'
    if rep.stopped_early:   # nothing reproduced the run: the closest rule, re-run to the end
        if args.rule or recorded_rule:
            rule_note += '; it does not reproduce the recorded targets'
        elif rule != configured:
            rule_note = 'inferred: matched the most recorded targets, not all'
        else:
            rule_note = 'config; no rule reproduces the recorded targets'
        settings.learner.rule = rule
        rep = rerun.rerun(tr, cycles, settings, run_, sim_test=sim_test)
    elif rule != configured:
        rule_note = 'inferred from the recorded targets'
    settings.learner.rule = rule
    box = settings.controller
    flight = recorded_flight(run_, box.x_lo[0], box.x_hi[0], rep.learner.reach_times, rep.learner.counts)
    return {'bag': bag, 'run': run_, 'settings': settings, 'transitions': tr, 'cycles_from': cycles_from,
            'rule_note': rule_note, 'seed_note': seed_note, 'sim_path': sim_path, 'rep': rep,
            'settings_from': ('the learner settings recorded in the bag' if recorded is not None
                              else _shown(learner_yaml)),
            'controller_from': ('the controller settings recorded in the bag'
                                if recorded_controller is not None else _shown(controller_yaml)),
            'tracking': tracking.tracking(run_, settings.tolerance), 'counts': learner_counts(run_),
            'sources': provenance(bag, run_), 'flight': flight}


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it is under it."""
    if path == RECORDED_SIM:
        return path
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _fmt(v, digits=4) -> str:
    return '-' if v is None or not np.isfinite(v) else f'{v:.{digits}f}'


def print_report(r: dict, out) -> None:
    """The human-readable report: run, reproduction, learning curve table, tracking."""
    run_, rep, tr, trk = r['run'], r['rep'], r['transitions'], r['tracking']
    c = r['settings'].learner
    span = run_.states.stamp[-1] - run_.states.stamp[0] if len(run_.states.stamp) else 0.0
    w = out.write
    ns = r['bag'].namespace
    w(f'bag {r["bag"].path}: {len(run_.states.t)} states over {span:.1f} s, '
      f'{len(run_.targets.t)} recorded targets' + (f', loop in namespace {ns}' if ns else '') + '\n')
    others = run_.diagnostics.left_out
    if others:
        w(f'/diagnostics: the statuses of hardware_id {hardware_id(ns)} only; left out '
          + ', '.join(f'{hw or "(none)"} {n}' for hw, n in sorted(others.items())) + '\n')
    rejected = ', '.join(f'{k} {v}' for k, v in sorted(tr.rejected.items())) or 'none'
    w(f'transitions: {len(tr)} accepted, rejected: {rejected}\n')
    w(f'sources: {r["sources"].describe()}\n')
    w(f'learner settings: {r["settings_from"]}\n')
    status = ('reproduced' if rep.complete else 'NOT reproduced') if rep.compared else '(none to compare)'
    w(f'learner re-run (rule {c.rule} [{r["rule_note"]}], seed {c.seed} [{r["seed_note"]}], '
      f'{rep.cycles} cycles at {r["cycles_from"]}): {rep.matched} of {rep.compared} recorded targets {status}'
      + (f', first mismatch at t={rep.first_mismatch:.2f} s' if rep.first_mismatch is not None else '')
      + f'; final active set {len(rep.learner.active)}'
      + (f' (recorded {r["counts"]["active_set_size"]})' if 'active_set_size' in r['counts'] else '') + '\n')
    if rep.nll_differs is not None:
        t, recorded, ours = rep.nll_differs
        w(f'  the re-run\'s fit first differs from the recorded learner\'s at t={t:.2f} s (NLL {ours:.6g}, '
          f'recorded {recorded:.6g}): they conditioned on other transitions or settings there\n')
    sim = r['sim_path'] is not None
    w(f'learning curve in flight time: RMSE of the next state on the transitions of the {rerun.AHEAD:.0f} s '
      'after each checkpoint (not yet seen by the model)'
      + (f', and on {rerun.SIM_TEST_SIZE} noise-free points of {_shown(r["sim_path"])}, beside the exact '
         'all-data reference' if sim else '') + '\n')
    head = f'{"t [s]":>7} {"points":>6} {"trans.":>6}  {"h [m]":>8} {"hdot [m/s]":>10}'
    if sim:
        head += f'  {"sim h [m]":>9} {"sim hdot":>9}  {"exact h":>8} {"exact hdot":>10}'
    w(head + '\n')
    rows = []
    if rep.prior_error is not None:
        rows.append(('prior', '-', '-', rep.prior_error[0], rep.prior_error[1], None, False))
    rows += [(f'{p.t:.1f}', str(p.points), str(p.transitions), p.heldout, p.sim, p.exact, p.refit)
             for p in rep.curve]
    for t, points, n_tr, held, sim_err, exact, refit in rows:
        line = f'{t:>7} {points:>6} {n_tr:>6}  {_fmt(held[0]):>8} {_fmt(held[1]):>10}'
        if sim:
            exact = exact if exact is not None else [None, None]
            line += f'  {_fmt(sim_err[0]):>9} {_fmt(sim_err[1]):>9}  {_fmt(exact[0]):>8} {_fmt(exact[1]):>10}'
        w(line + (' *' if refit else '') + '\n')
    if rep.curve:
        w('  (* hyperparameters refitted at that cycle; prior = the nominal linear model alone, on every '
          'transition; exact = the same hyperparameters conditioned exactly on every transition so far)\n')
    times = trk.times()
    tol = ', '.join(f'{v:g}' for v in trk.tolerance)
    w(f'tracking (controller tolerance [{tol}] of {r["controller_from"]}): {len(trk.targets)} targets, '
      f'reached {trk.reached}'
      + (f' (time to reach median {np.median(times):.2f} s, max {times.max():.2f} s)' if len(times) else '')
      + f', abandoned {trk.abandoned}, open at the end {trk.open}')
    counts = r['counts']
    if 'reached' in counts or 'abandoned' in counts:
        w(f'; learner (reach tolerance {c.reach_tolerance:g} of the box): '
          f'reached {counts.get("reached", 0)}, abandoned {counts.get("abandoned", 0)}')
    w('\n')
    w(f'flight: {r["flight"].line()}\n')


def write_csv(path: Path, r: dict) -> Path:
    """One row per flight-time checkpoint (the nominal model first, t empty): errors per output."""
    rep = r['rep']
    nan2 = [np.nan, np.nan]
    with open(path, 'w', newline='') as f:
        out = csv.writer(f)
        out.writerow(['t', 'points', 'transitions', 'ahead_rmse_h', 'ahead_rmse_hdot', 'sim_rmse_h',
                      'sim_rmse_hdot', 'exact_rmse_h', 'exact_rmse_hdot', 'refit'])
        rows = []
        if rep.prior_error is not None:
            rows.append(('', 0, 0, rep.prior_error[0], rep.prior_error[1], None, ''))
        rows += [(f'{p.t:.3f}', p.points, p.transitions, p.heldout, p.sim, p.exact, int(p.refit))
                 for p in rep.curve]
        for t, points, n_tr, held, sim, exact, refit in rows:
            values = (*held, *(sim if sim is not None else nan2), *(exact if exact is not None else nan2))
            out.writerow([t, points, n_tr, *(f'{v:.6g}' for v in values), refit])
    return path


def plot(path: Path, r: dict) -> Path:
    """Height and speed RMSE against flight time: measured ahead, noise-free sim, exact reference."""
    rep = r['rep']
    t = np.array([p.t for p in rep.curve])
    held = np.array([p.heldout for p in rep.curve])
    sim = np.array([p.sim for p in rep.curve]) if rep.curve[0].sim is not None else None
    exact = [p.exact for p in rep.curve]

    def draw(ax, j):
        ax.plot(t, held[:, j], 'o-', label=f'next {rerun.AHEAD:.0f} s of flight (measured)')
        if sim is not None:
            ax.plot(t, sim[:, j], 's-', label='noise-free sim')
            done = [k for k, e in enumerate(exact) if e is not None]
            if done:
                ax.plot(t[done], [exact[k][j] for k in done], 'x:', label='exact all-data reference, sim')
        if rep.prior_error is not None:
            ax.axhline(rep.prior_error[0][j], color='C0', ls=':', lw=1, label='nominal model, measured')
            if rep.prior_error[1] is not None:
                ax.axhline(rep.prior_error[1][j], color='C1', ls=':', lw=1, label='nominal model, sim')
    c = r['settings'].learner
    return learning_curve(path, draw, 'flight time [s]', [f'RMSE of next {name}' for name in HEAVE_OUTPUTS],
                          f'{r["bag"].path.name}: rule {c.rule}, {len(rep.learner.active)} points, '
                          f'{len(rep.learner.posterior)} transitions in the posterior')
