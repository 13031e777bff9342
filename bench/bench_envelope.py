"""Flying inside the room: the numpy closed loop with walls, viable targets and each controller.

Seeds x blimps (realistic preset, the held-out blimp of `blimp experiment settings`) x controller
(config/controller.yaml's LQR tracker with run-up, controller: lqr, and the MPC, the default),
300 s each, the shipped learner: the flight figures (evaluation/flight.py) and the learned /
nominal RMSE at the end, on the whole box and on the states the blimp may visit (visitable_set).

Run: .venv/bin/python bench/bench_envelope.py [--seeds 4] [--duration 300]
"""
import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from blimp_learning.apps.experiments.settings import BLIMPS, flight_loop
from blimp_learning.evaluation.loop import held_out_set, nominal_rmse, rmse, visitable_set
from blimp_learning.evaluation.room_figure import room_figure


def fly(seed: int, blimp: dict, controller: str, duration: float) -> tuple:
    """(FlightSummary, learned / nominal RMSE (h, ḣ) on the box, the same on the visitable states)."""
    loop = flight_loop(seed, blimp)
    c = replace(loop.controller, controller=controller).validate()
    loop.supervisor.configure(*c.supervisor_settings())
    loop.run(duration)
    ratios = []
    for draw in (held_out_set, visitable_set):
        test = draw(loop.sim.model, 500, seed=10_000 + seed)
        ratios.append(rmse(loop.learner.model, *test) / nominal_rmse(loop.learner.config, *test))
    return (loop.summary(), *ratios, loop)


def solve_cell(summaries) -> str:
    """'mean / p99' [ms] of the flights' solves, the worst p99; 'none' for the LQR tracker (no solves)."""
    mean = [x.solve_mean for x in summaries if np.isfinite(x.solve_mean)]
    p99 = [x.solve_p99 for x in summaries if np.isfinite(x.solve_p99)]
    return f'{np.mean(mean):.2f} / {max(p99):.2f}' if mean else 'none'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--duration', type=float, default=300.0)
    parser.add_argument('--blimps', nargs='+', default=list(BLIMPS), choices=list(BLIMPS))
    parser.add_argument('--controllers', nargs='+', default=['lqr', 'mpc'], choices=['lqr', 'mpc'])
    parser.add_argument('--no-header', action='store_true', help='rows only (to join parallel runs)')
    parser.add_argument('--figure', type=Path, help="write the room figure of the first blimp's first "
                        "controller's seed 0 here (docs/architecture.md §3) and stop")
    args = parser.parse_args()
    if args.figure:
        name, controller = args.blimps[0], args.controllers[0]
        loop = fly(0, BLIMPS[name], controller, args.duration)[-1]
        targets = np.array([np.concatenate([p.s_star, p.a_star]) for _, p in loop.record.publications])
        states = np.column_stack([loop.record.h, loop.record.hdot])
        title = f'{name} blimp, {controller}, seed 0, {args.duration:g} s: the viable set of the final model'
        walls = (loop.sim.model.h_min, loop.sim.model.h_max)
        print(room_figure(args.figure, loop.learner, states, targets, walls, title=title))
        return
    if not args.no_header:
        print('| blimp | controller | outside > 5 cm (max over seeds) | max abs h | contacts (total) | '
              'reached | median s to reach | saturated | solve ms mean / p99 | h / nominal (max) | '
              'hdot / nominal (max) | visitable h (max) | visitable hdot (max) |')
        print('|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    for name in args.blimps:
        blimp = BLIMPS[name]
        for controller in args.controllers:
            runs = [fly(seed, blimp, controller, args.duration) for seed in range(args.seeds)]
            s = [r[0] for r in runs]
            err = np.array([r[1] for r in runs])
            visit = np.array([r[2] for r in runs])
            reached, ended = sum(x.reached for x in s), sum(x.reached + x.abandoned for x in s)
            out = [100 * x.outside for x in s]
            cells = [name, controller, f'{np.mean(out):.1f} % ({max(out):.1f} %)',
                     f'{max(x.max_abs_h for x in s):.2f} m', f'{sum(x.contacts for x in s)}',
                     f'{reached}/{ended} ({100 * reached / max(ended, 1):.0f} %)',
                     f'{np.nanmedian([x.median_reach for x in s]):.1f}',
                     f'{100 * np.mean([x.saturated for x in s]):.0f} %',
                     solve_cell(s),
                     f'{err[:, 0].mean():.2f} ({err[:, 0].max():.2f})',
                     f'{err[:, 1].mean():.2f} ({err[:, 1].max():.2f})',
                     f'{visit[:, 0].mean():.2f} ({visit[:, 0].max():.2f})',
                     f'{visit[:, 1].mean():.2f} ({visit[:, 1].max():.2f})']
            print('| ' + ' | '.join(cells) + ' |', flush=True)


if __name__ == '__main__':
    main()
