"""Goal heights flown with the learned model, the nominal one, and the nominal one with integral action.

The numpy closed loop (experiments.settings.flight_loop: config/learner.yaml, config/controller.yaml's
MPC) on the realistic preset and the held-out blimp of `blimp experiment settings`: 300 s of
exploration, then, from that same moment (the sim, its lift and noise stream, the learner's state,
copied), three flights of the same goals:

* learned: the learner as configured (learning goes on at the goals);
* nominal: ``learning: false`` (the nominal model published, no fit);
* nominal + integral: the same with the controller's ``integral.gain`` (control/integral.py).

The goals: a step sequence (0.5, −0.5, 0.8, 0 m, STEP_HOLD s each) then a slow sine 0.5 sin(2πt/30) m
for two periods, sent as goals every state (4 Hz). Per flight: the RMS height error of the steps
(over every goal's whole span) and of the sine, rise time, overshoot, settling time and steady-state
error per step (evaluation/goal_metrics.py), wall contacts and the share of states outside the box
by more than 5 cm during the goals. The table gives means over seeds (worst seed in brackets) and
the learned ÷ nominal and learned ÷ nominal-with-integral RMS ratios (mean of the per-seed ratios;
seeds within the issue's ratio).

Run: .venv/bin/python bench/bench_goals.py [--seeds 20] [--jobs 2] [--out docs/results/bench/bench_goals.txt]
"""
import argparse
import copy
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from blimp_learning.apps.experiments import parallel
from blimp_learning.apps.experiments.settings import BLIMPS, flight_loop
from blimp_learning.bag.settings import with_changes
from blimp_learning.control.integral import IntegralParams
from blimp_learning.evaluation.flight import OUTSIDE_MARGIN
from blimp_learning.evaluation.goal_metrics import goal_metrics
from blimp_learning.evaluation.loop import ClosedLoop

STEPS, STEP_HOLD = (0.5, -0.5, 0.8, 0.0), 40.0     # m, s each
SINE_AMPLITUDE, SINE_PERIOD, SINE_PERIODS = 0.5, 30.0, 2
VARIANTS = ('learned', 'nominal', 'nominal+integral')
TARGETS = {'nominal': 0.5, 'nominal+integral': 0.8}   # the learned ÷ baseline RMS at most


def branch(loop: ClosedLoop, variant: str, gain: float) -> ClosedLoop:
    """A loop that goes on from ``loop``'s moment (copies of its sim, learner and pairer) as ``variant``."""
    config = with_changes(loop.learner.config, learning=variant == 'learned').validate()
    controller = loop.controller
    if variant == 'nominal+integral':
        controller = replace(controller, integral=IntegralParams(gain=gain)).validate()
    new = ClosedLoop(copy.deepcopy(loop.sim), config, controller, loop.retrain_period)
    new.learner, new.pairer = copy.deepcopy(loop.learner), copy.deepcopy(loop.pairer)
    new.learner.config, new.next_cycle = config, loop.next_cycle
    return new


def fly_goals(loop: ClosedLoop) -> dict:
    """Fly the steps and the sine; the figures of this flight."""
    dt, contacts0, steps, h_all, step_err = loop.sim.model.dt, loop.sim.contacts, [], [], []
    for goal in STEPS:
        t0, n0 = loop.sim.t, len(loop.record.h)
        loop.set_goal(goal)
        loop.run(STEP_HOLD)
        h = np.asarray(loop.record.h[n0:])
        steps.append(goal_metrics(t0 + dt * np.arange(len(h)), h, t0, t0 + STEP_HOLD + 1e-9, goal))
        h_all.append(h)
        step_err.append(h - goal)
    t0, errors = loop.sim.t, []
    for _ in range(int(round(SINE_PERIODS * SINE_PERIOD / dt))):
        ref = SINE_AMPLITUDE * np.sin(2 * np.pi * (loop.sim.t - t0) / SINE_PERIOD)
        loop.set_goal(ref)
        loop.step()
        errors.append(loop.record.h[-1] - ref)
        h_all.append(loop.record.h[-1:])
    h_all = np.concatenate(h_all)
    lo, hi = loop.learner.lo[0], loop.learner.hi[0]
    step_err = np.concatenate(step_err)
    return {'steps_rms': float(np.sqrt(np.mean(step_err ** 2))),
            'sine_rms': float(np.sqrt(np.mean(np.square(errors)))),
            'rise': float(np.nanmean([m.rise_time for m in steps])),
            'never_rose': sum(not np.isfinite(m.rise_time) for m in steps),
            'overshoot': float(np.mean([m.overshoot for m in steps])),
            'settling': float(np.nanmean([m.settling_time for m in steps])),
            'unsettled': sum(not np.isfinite(m.settling_time) for m in steps),
            'steady': float(np.mean([abs(m.steady_error) for m in steps])),
            'contacts': loop.sim.contacts - contacts0,
            'outside': float(np.mean((h_all < lo - OUTSIDE_MARGIN) | (h_all > hi + OUTSIDE_MARGIN))),
            'trim_error': float(loop.learner.trim - loop.sim.model.trim_action())}


def fly(seed: int, blimp: str, explore: float, gain: float) -> dict:
    """One seed on one blimp: explore, then each variant's goal flight from the same moment."""
    loop = flight_loop(seed, BLIMPS[blimp])
    loop.run(explore)
    return {v: fly_goals(branch(loop, v, gain)) for v in VARIANTS}


def table(results: dict, seeds: int) -> list:
    """Markdown lines: per blimp and variant the figures, then the ratios."""
    lines = ['| blimp | flown with | steps RMS [m] | sine RMS [m] | rise [s] | overshoot [m] | settling [s] '
             '(unsettled) | abs steady-state error [m] | contacts | outside > 5 cm | trim − true |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for blimp, runs in results.items():
        for v in VARIANTS:
            r = {k: np.array([run[v][k] for run in runs]) for k in runs[0][v]}
            lines.append(f'| {blimp} | {v} | {r["steps_rms"].mean():.3f} ({r["steps_rms"].max():.3f}) | '
                         f'{r["sine_rms"].mean():.3f} ({r["sine_rms"].max():.3f}) | '
                         f'{np.nanmean(r["rise"]):.1f} | '
                         f'{r["overshoot"].mean():.3f} ({r["overshoot"].max():.3f}) | '
                         f'{np.nanmean(r["settling"]):.1f} ({r["unsettled"].sum()}) | '
                         f'{r["steady"].mean():.3f} ({r["steady"].max():.3f}) | {r["contacts"].sum()} | '
                         f'{100 * r["outside"].mean():.2f} % ({100 * r["outside"].max():.2f} %) | '
                         f'{r["trim_error"].mean():+.3f} ({np.abs(r["trim_error"]).max():.3f}) |')
    lines += ['', f'Learned ÷ baseline RMS, mean of {seeds} per-seed ratios (worst seed; seeds within the '
              'target):', '', '| blimp | baseline (target) | steps | sine | all goals |',
              '|---|---|---|---|---|']
    for blimp, runs in results.items():
        for base, target in TARGETS.items():
            cells = []
            for key in ('steps_rms', 'sine_rms', 'all'):
                ratio = np.array([_all(run['learned'], key) / _all(run[base], key) for run in runs])
                within = int(np.sum(ratio <= target))
                cells.append(f'{ratio.mean():.2f} ({ratio.max():.2f}; {within}/{len(ratio)})')
            lines.append(f'| {blimp} | {base} (≤ {target}) | ' + ' | '.join(cells) + ' |')
    return lines


def _all(figures: dict, key: str) -> float:
    """A flight's RMS of ``key``; 'all': of the steps' and the sine's errors together (by duration)."""
    if key != 'all':
        return figures[key]
    w = len(STEPS) * STEP_HOLD, SINE_PERIODS * SINE_PERIOD
    return float(np.sqrt((w[0] * figures['steps_rms'] ** 2 + w[1] * figures['sine_rms'] ** 2) / sum(w)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--explore', type=float, default=300.0, help='s of exploration before the goals')
    parser.add_argument('--blimps', nargs='+', default=list(BLIMPS), choices=list(BLIMPS))
    parser.add_argument('--integral-gain', type=float, default=0.1,
                        help='the baseline\'s integral.gain (0.1: the best RMS of 0.05, 0.1, 0.2, 0.4 on two '
                             'realistic seeds)')
    parser.add_argument('--out', type=Path, help='also write the table here')
    parallel.add_arguments(parser)
    args = parser.parse_args()
    t0 = time.monotonic()
    tasks = [(seed, blimp, args.explore, args.integral_gain)
             for blimp in args.blimps for seed in range(args.seeds)]
    flown = parallel.run_flights(fly, tasks, args.jobs, args.backend, args.scheduler,
                                 label=lambda i, _: f'{tasks[i][1]} seed {tasks[i][0]}')
    results = {}
    for (_, blimp, *_), (got, _, _) in zip(tasks, flown, strict=True):
        results.setdefault(blimp, []).append(got)
    head = [f'# bench_goals: {args.seeds} seeds, {args.explore:g} s of exploration, then steps '
            f'{", ".join(f"{s:g}" for s in STEPS)} m ({STEP_HOLD:g} s each) and a sine '
            f'±{SINE_AMPLITUDE:g} m, period {SINE_PERIOD:g} s ({SINE_PERIODS} periods, a goal every state); '
            f'nominal+integral: integral.gain {args.integral_gain:g}; {time.monotonic() - t0:.0f} s wall, '
            f'--jobs {args.jobs}', '']
    text = '\n'.join(head + table(results, args.seeds)) + '\n'
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
