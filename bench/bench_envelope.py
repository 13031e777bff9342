"""Flying inside the room: the numpy closed loop with walls, viable targets and each controller.

Seeds x blimps (realistic preset, the held-out blimp of `blimp experiment settings`) x controller
(config/controller.yaml's LQR tracker with run-up, and the MPC, controller: mpc), 300 s each, the
shipped learner: the flight figures (evaluation/flight.py) and the learned / nominal RMSE at the end.

Run: .venv/bin/python bench/bench_envelope.py [--seeds 4] [--duration 300]
"""
import argparse
from dataclasses import replace

import numpy as np

from blimp_learning.apps.experiments.settings import BLIMPS, flight_loop
from blimp_learning.evaluation.loop import held_out_set, nominal_rmse, rmse


def fly(seed: int, blimp: dict, controller: str, duration: float) -> tuple:
    """(FlightSummary, learned / nominal RMSE (h, ḣ)) of one flight."""
    loop = flight_loop(seed, blimp)
    c = replace(loop.controller, controller=controller).validate()
    loop.supervisor.configure(*c.supervisor_settings())
    loop.run(duration)
    test = held_out_set(loop.sim.model, 500, seed=10_000 + seed)
    return loop.summary(), rmse(loop.learner.model, *test) / nominal_rmse(loop.learner.config, *test)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--duration', type=float, default=300.0)
    args = parser.parse_args()
    print('| blimp | controller | outside > 5 cm (max over seeds) | max abs h | contacts (total) | reached | '
          'median s to reach | saturated | solve ms mean / p99 | h / nominal (max) | hdot / nominal (max) |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for name, blimp in BLIMPS.items():
        for controller in ('lqr', 'mpc'):
            runs = [fly(seed, blimp, controller, args.duration) for seed in range(args.seeds)]
            s = [r[0] for r in runs]
            err = np.array([r[1] for r in runs])
            reached, ended = sum(x.reached for x in s), sum(x.reached + x.abandoned for x in s)
            out = [100 * x.outside for x in s]
            cells = [name, controller, f'{np.mean(out):.1f} % ({max(out):.1f} %)',
                     f'{max(x.max_abs_h for x in s):.2f} m', f'{sum(x.contacts for x in s)}',
                     f'{reached}/{ended} ({100 * reached / max(ended, 1):.0f} %)',
                     f'{np.nanmedian([x.median_reach for x in s]):.1f}',
                     f'{100 * np.mean([x.saturated for x in s]):.0f} %',
                     f'{np.nanmean([x.solve_mean for x in s]):.2f} / '
                     f'{np.nanmax([x.solve_p99 for x in s]):.2f}',
                     f'{err[:, 0].mean():.2f} ({err[:, 0].max():.2f})',
                     f'{err[:, 1].mean():.2f} ({err[:, 1].max():.2f})']
            print('| ' + ' | '.join(cells) + ' |', flush=True)


if __name__ == '__main__':
    main()
