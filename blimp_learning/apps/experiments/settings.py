"""`blimp experiment settings`: learner settings compared in flight time on two blimps, without ROS.

The numpy closed loop (``loop.ClosedLoop``: the sim, pairing, learner and LQR tracker the nodes
wrap) flies each seed with config/learner.yaml changed by each ``--variant``, on the realistic
preset and on another blimp none of the defaults were chosen on (HELD_OUT: other mass, thrust,
drag, lift, asymmetry, motor lag and drift). At the flight-time checkpoints the learner's model is
scored on 500 held-out state-actions against the noise-free blimp of that moment, as a ratio to
the nominal model's error. Writes runs.csv and summary.md (mean and max over seeds).

``--lift-step T:L0`` sets the blimp's net lift to L0 [N] at flight time T (a sudden change, e.g. a
dropped ballast or a gust-loaded envelope) and scores the model also 10, 30, 60, 120 and 300 s
after it; the summary then gives the change detector's alarms per hour of flight before the step
and its delay after it. ``--jobs N`` flies N at once (``parallel``); runs.csv is the same.
"""
import argparse
import csv
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from blimp_learning.apps.experiments import parallel
from blimp_learning.bag.settings import controller_settings, load_settings, with_changes
from blimp_learning.evaluation.loop import ClosedLoop, flight_checkpoints, held_out_set, nominal_rmse, rmse
from blimp_learning.online.config import LearnerConfig
from blimp_learning.share import config_dir
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

#: A blimp for judging, not tuning: heavier, more thrust and drag, more lift, less asymmetric, a
#: slower motor, a faster leak and a larger temperature walk than the realistic preset.
HELD_OUT = {'m': 1.5, 'm_a': 0.9, 'k_T': 0.35, 'c1': 0.1, 'c2': 0.6, 'L0': 0.03, 'reverse_thrust_ratio': 0.7,
            'tau_m': 0.2, 'L0_rate': -1e-5, 'L0_walk': 5e-4}
BLIMPS = {'realistic': {}, 'held-out': HELD_OUT}
AFTER_STEP = (10.0, 30.0, 60.0, 120.0, 300.0)   # s after a lift step at which the model is scored also


def learner_config() -> LearnerConfig:
    """config/learner.yaml as a validated LearnerConfig, read as the learner node reads it."""
    return load_settings(config_dir() / 'learner.yaml').learner


def flight_loop(seed: int, blimp: dict, changes: Optional[dict] = None) -> ClosedLoop:
    """The numpy closed loop of one flight, its learner's settings in ``loop.learner.config``.

    The realistic preset changed by ``blimp``, config/learner.yaml changed by ``changes`` and
    ``seed``, the controller of config/controller.yaml (tracker, run-up, box, safe command, timeout).
    """
    config = with_changes(learner_config(), seed=seed, **(changes or {})).validate()
    return ClosedLoop(Simulation(BlimpHeave.realistic(**blimp), [0.0, 0.0], seed, CommandHold([0.0], 1.0)),
                      config, controller_settings(config_dir() / 'controller.yaml'))


def fly(seed: int, blimp: dict, duration: float, changes: dict, lift_step: Optional[tuple] = None) -> list:
    """One flight: (t, learned/nominal h, learned/nominal ḣ) per checkpoint, and the alarm times.

    The alarm times are the flight times at which the learner detected a change. ``lift_step``
    (T, L0): the net lift becomes L0 at flight time T.
    """
    loop = flight_loop(seed, blimp, changes)
    config = loop.learner.config
    times = set(flight_checkpoints(duration))
    if lift_step is not None:
        times |= {lift_step[0]} | {lift_step[0] + d for d in AFTER_STEP if lift_step[0] + d < duration}
    rows = []
    for t in sorted(times):
        loop.run(t - loop.sim.t)
        test = held_out_set(loop.sim.model, 500, seed=10_000 + seed)
        nominal = nominal_rmse(config, *test)
        learned = rmse(loop.learner.model, *test) if loop.learner.fitted else nominal
        rows.append((t, *(learned / nominal)))
        if lift_step is not None and abs(t - lift_step[0]) < 1e-9:
            loop.sim.replace_model(loop.sim.model.replaced(L0=lift_step[1]), keep_lift=False)
    detected = [r.t for r in loop.record.reports if r.reason.startswith('change detected')]
    return rows, detected


def detection_lines(detected: dict, duration: float, step_t: Optional[float]) -> list:
    """Table lines per (blimp, variant): alarms per hour of flight before the step, and delays.

    Before the step means in the whole flight without one; the delay is that of the first alarm
    after the step, median and largest over the seeds that had one.
    """
    lines = ['| blimp | variant | alarms per hour before the step | detected after the step '
             '| delay [s]: median, max |', '|---|---|---|---|---|']
    for (blimp, name), per_seed in detected.items():
        before = step_t if step_t is not None else duration
        false = sum(sum(t < before for t in ts) for ts in per_seed)
        cells = [f'{false / (len(per_seed) * before / 3600):.2f} ({false} in {len(per_seed)} flights)']
        if step_t is None:
            cells += ['-', '-']
        else:
            delays = [min(t for t in ts if t >= step_t) - step_t
                      for ts in per_seed if any(t >= step_t for t in ts)]
            cells.append(f'{len(delays)} of {len(per_seed)}')
            cells.append(f'{np.median(delays):.1f}, {max(delays):.1f}' if delays else '-')
        lines.append(f'| {blimp} | {name} | ' + ' | '.join(cells) + ' |')
    return lines


def parse_lift_step(text: str) -> tuple:
    """'T:L0' → (T [s], L0 [N])."""
    try:
        t, lift = (float(v) for v in text.split(':'))
    except ValueError:
        raise SystemExit(f'blimp experiment settings: --lift-step {text!r}: '
                         'expected T:L0, e.g. 300:-0.03') from None
    if not 0 < t:
        raise SystemExit(f'blimp experiment settings: --lift-step {text!r}: T must be positive')
    return t, lift


def parse_variant(text: str) -> tuple:
    """'name:key=value,key=value' → (name, {key: value}) with YAML-typed values."""
    name, _, body = text.partition(':')
    changes = {}
    for item in filter(None, body.split(',')):
        key, _, value = item.partition('=')
        if key not in LearnerConfig.__dataclass_fields__:
            raise SystemExit(f'blimp experiment settings: {key!r} is not a learner setting')
        changes[key] = yaml.safe_load(value)
    return name, changes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `blimp experiment settings`."""
    parser.add_argument('--seeds', type=int, default=8)
    parser.add_argument('--duration', type=float, default=300.0, help='simulated seconds per flight')
    parser.add_argument('--blimps', nargs='+', default=list(BLIMPS), choices=list(BLIMPS))
    parser.add_argument('--variant', action='append', default=None,
                        help="name:key=value,... (repeat; default: config/learner.yaml as it is)")
    parser.add_argument('--lift-step', type=parse_lift_step, default=None, metavar='T:L0',
                        help='set the net lift to L0 [N] at flight time T [s]')
    parser.add_argument('--out', default='results/settings')
    parallel.add_arguments(parser)


def run(args) -> int:
    """Fly every (blimp, variant, seed); write runs.csv and summary.md under --out."""
    variants = [parse_variant(v) for v in (args.variant or ['config:'])]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, detected = [], {}
    flights = [(blimp, name, changes, seed) for blimp in args.blimps for name, changes in variants
               for seed in range(args.seeds)]
    tasks = [(seed, BLIMPS[blimp], args.duration, changes, args.lift_step)
             for blimp, _, changes, seed in flights]
    labels = [f'{blimp} {name} seed {seed}' for blimp, name, _, seed in flights]
    flown = parallel.run_flights(fly, tasks, args.jobs, args.backend, args.scheduler,
                                 label=lambda i, result: labels[i])
    for (blimp, name, _, seed), ((got, alarms), _, _) in zip(flights, flown, strict=True):
        rows += [(blimp, name, seed, *r) for r in got]
        detected.setdefault((blimp, name), []).append(alarms)
    with open(out / 'runs.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['blimp', 'variant', 'seed', 't', 'h_ratio', 'hdot_ratio'])
        w.writerows(rows)
    times = sorted({r[3] for r in rows})
    lines = ['| blimp | variant | ' + ' | '.join(f'{t:.0f} s: h, ḣ (max)' for t in times) + ' |',
             '|---|---|' + '---|' * len(times)]
    for blimp in args.blimps:
        for name, _ in variants:
            cells = []
            for t in times:
                r = np.array([x[4:] for x in rows if x[:2] == (blimp, name) and x[3] == t])
                mean, top = r.mean(axis=0), r.max(axis=0)
                cells.append(f'{mean[0]:.2f}, {mean[1]:.2f} ({top[0]:.2f}, {top[1]:.2f})')
            lines.append(f'| {blimp} | {name} | ' + ' | '.join(cells) + ' |')
    spec = '; '.join(f'{n}: {c or "config/learner.yaml"}' for n, c in variants)
    if args.lift_step is not None:
        spec += f'; the net lift set to {args.lift_step[1]:g} N at {args.lift_step[0]:g} s'
    lines += ['', 'Change detector:', ''] + detection_lines(detected, args.duration,
                                                         args.lift_step and args.lift_step[0])
    summary = '\n'.join(lines)
    (out / 'summary.md').write_text(
        f'# Learner settings in flight time (numpy closed loop)\n\n'
        f'{args.seeds} seeds, {args.duration:.0f} s, '
        f'learned / nominal RMSE on 500 noise-free held-out state-actions of the blimp of that moment '
        f'(mean over seeds, max in brackets). Variants: {spec}.\n\n{summary}\n')
    print(summary)
    return 0
