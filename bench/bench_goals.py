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

What bounds the steps' RMS: a step's RMS over its whole span is nearly all its first seconds (the
flight across the room, at most the thrust; 96-98 % of the squared error lies in each step's first
10 s, measured), which every model shares. Beside the flights the table gives, per seed, the steps'
RMS of a time-optimal flight that stops on each goal (``time_optimal``: full thrust toward the goal,
full thrust back to stop on it, then no error at all; the sim's own noise-free dynamics at the lift
of that moment, from the flight's starting state, each later step from rest at the goal before) and
its ratio to the nominal flight's. It is no strict bound (a flight that overshoots arrives sooner:
the learned flights match it); a strict one, full thrust until the goal is first crossed and no
error after, is 0.237 m (realistic) and 0.242 m (held-out) from rest at each goal before
(docs/results/goals/analysis.txt). The RMS of the steps after each step's first
STEP_TRANSIENT seconds (over the whole span's length, so that the two parts' squares add up to the
steps' RMS) is what a model can change.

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
STEP_TRANSIENT = 10.0                               # s: a step's first seconds, its flight across the room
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
    bound = time_optimal(loop.sim.model, loop.sim.state)
    for goal in STEPS:
        t0, n0 = loop.sim.t, len(loop.record.h)
        loop.set_goal(goal)
        loop.run(STEP_HOLD)
        h = np.asarray(loop.record.h[n0:])
        steps.append(goal_metrics(t0 + dt * np.arange(len(h)), h, t0, t0 + STEP_HOLD + 1e-9, goal))
        h_all.append(h)
        step_err.append(h - goal)
    trim_error = float(loop.learner.trim - loop.sim.model.trim_action())   # at rest at the last step's goal
    t0, errors = loop.sim.t, []
    for _ in range(int(round(SINE_PERIODS * SINE_PERIOD / dt))):
        ref = SINE_AMPLITUDE * np.sin(2 * np.pi * (loop.sim.t - t0) / SINE_PERIOD)
        loop.set_goal(ref)
        loop.step()
        errors.append(loop.record.h[-1] - ref)
        h_all.append(loop.record.h[-1:])
    h_all = np.concatenate(h_all)
    lo, hi = loop.learner.lo[0], loop.learner.hi[0]
    late = np.concatenate([e[int(round(STEP_TRANSIENT / dt)):] for e in step_err])
    step_err = np.concatenate(step_err)
    return {'steps_rms': float(np.sqrt(np.mean(step_err ** 2))),
            'steps_late_rms': float(np.sqrt(np.sum(late ** 2) / step_err.size)),
            'bound_rms': bound,
            'sine_rms': float(np.sqrt(np.mean(np.square(errors)))),
            'rise': float(np.nanmean([m.rise_time for m in steps])),
            'never_rose': sum(not np.isfinite(m.rise_time) for m in steps),
            'overshoot': float(np.mean([m.overshoot for m in steps])),
            'settling': float(np.nanmean([m.settling_time for m in steps])),
            'unsettled': sum(not np.isfinite(m.settling_time) for m in steps),
            'steady': float(np.mean([abs(m.steady_error) for m in steps])),
            'contacts': loop.sim.contacts - contacts0,
            'outside': float(np.mean((h_all < lo - OUTSIDE_MARGIN) | (h_all > hi + OUTSIDE_MARGIN))),
            'trim_error': trim_error}


def time_optimal(model, state) -> float:
    """The steps' RMS of a time-optimal flight of STEPS on ``model`` (noise-free, its lift held).

    Per step: full thrust toward the goal until a switch time, then full thrust back until ḣ
    turns, the switch found by bisection so that the stop is on the goal (a bang-bang flight,
    the motor's lag and the weaker reverse thrust included); from the stop on, no error. The
    first step starts from ``state`` (the sim's full state), each later one from rest at the
    goal before with the hover's thrust.
    """
    model = model.replaced(L0_rate=0.0, L0_walk=0.0)
    n, errors, start = int(round(STEP_HOLD / model.dt)), [], np.asarray(state, dtype=float)
    for goal in STEPS:
        def fly(switch, start=start, goal=goal):
            s, d, h = start.copy(), 1.0 if goal >= start[0] else -1.0, []
            for k in range(n):
                h.append(s[0])
                a = d if k * model.dt < switch else -d
                s = model.step(s, np.array([a]), noise_free=True)
                if k * model.dt >= switch and s[1] * d <= 0:
                    return np.array(h + [s[0]]), d
            return np.array(h), d
        lo, hi = 0.0, STEP_HOLD
        for _ in range(40):   # the latest switch that does not stop past the goal
            h, d = fly(0.5 * (lo + hi))
            lo, hi = (lo, 0.5 * (lo + hi)) if d * (h[-1] - goal) > 0 else (0.5 * (lo + hi), hi)
        h, _ = fly(lo)
        e = np.zeros(n)
        e[:min(n, h.size)] = h[:n] - goal
        errors.append(e)
        start = model.full_state(np.array([goal, 0.0]), np.array([model.trim_action()]))
    return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


def fly(seed: int, blimp: str, explore: float, gain: float) -> dict:
    """One seed on one blimp: explore, then each variant's goal flight from the same moment."""
    loop = flight_loop(seed, BLIMPS[blimp])
    loop.run(explore)
    return {v: fly_goals(branch(loop, v, gain)) for v in VARIANTS}


def table(results: dict, seeds: int) -> list:
    """Markdown lines: per blimp and variant the figures, then the ratios."""
    lines = ['| blimp | flown with | steps RMS [m] | of it after 10 s [m] | sine RMS [m] | rise [s] | '
             'overshoot [m] | settling [s] (unsettled) | abs steady-state error [m] | contacts | '
             'outside > 5 cm | trim − true |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for blimp, runs in results.items():
        for v in VARIANTS:
            r = {k: np.array([run[v][k] for run in runs]) for k in runs[0][v]}
            lines.append(f'| {blimp} | {v} | {r["steps_rms"].mean():.3f} ({r["steps_rms"].max():.3f}) | '
                         f'{r["steps_late_rms"].mean():.3f} ({r["steps_late_rms"].max():.3f}) | '
                         f'{r["sine_rms"].mean():.3f} ({r["sine_rms"].max():.3f}) | '
                         f'{np.nanmean(r["rise"]):.1f} | '
                         f'{r["overshoot"].mean():.3f} ({r["overshoot"].max():.3f}) | '
                         f'{np.nanmean(r["settling"]):.1f} ({r["unsettled"].sum()}) | '
                         f'{r["steady"].mean():.3f} ({r["steady"].max():.3f}) | {r["contacts"].sum()} | '
                         f'{100 * r["outside"].mean():.2f} % ({100 * r["outside"].max():.2f} %) | '
                         f'{r["trim_error"].mean():+.3f} ({np.abs(r["trim_error"]).max():.3f}) |')
    lines += ['', 'The steps\' RMS of a time-optimal flight stopping on each goal (full thrust there and '
              'back, no error after the stop; mean, worst seed) and its ratio to the baselines\' (mean of '
              'the per-seed ratios; range): no strict bound, a flight overshooting arrives sooner', '',
              '| blimp | time-optimal steps RMS [m] | ÷ nominal | ÷ nominal+integral |', '|---|---|---|---|']
    for blimp, runs in results.items():
        bound = np.array([run['learned']['bound_rms'] for run in runs])
        cells = [f'{bound.mean():.3f} ({bound.max():.3f})']
        for base in TARGETS:
            ratio = bound / np.array([run[base]['steps_rms'] for run in runs])
            cells.append(f'{ratio.mean():.2f} ({ratio.min():.2f}-{ratio.max():.2f})')
        lines.append(f'| {blimp} | ' + ' | '.join(cells) + ' |')
    lines += ['', f'Learned ÷ baseline RMS, mean of {seeds} per-seed ratios (worst seed; seeds within the '
              'target; steps after 10 s: no target, what a model can change):', '',
              '| blimp | baseline (target) | steps | steps after 10 s | sine | all goals |',
              '|---|---|---|---|---|---|']
    for blimp, runs in results.items():
        for base, target in TARGETS.items():
            cells = []
            for key in ('steps_rms', 'steps_late_rms', 'sine_rms', 'all'):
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
