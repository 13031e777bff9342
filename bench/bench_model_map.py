"""What the model map costs the learner per cycle (goal ≤ 5 ms), against the cycle itself.

Flies the numpy closed loop with config/learner.yaml (the demo's learner, the realistic blimp) for
300 s and, after every cycle, draws the map the node publishes (``evaluation.model_map.model_map``
at the published target, size from config/learner.yaml) and converts it to the Image message, one
BLAS thread as the node runs. As the node does, the viable lattice hatched on it
(``model_map.ViableLattice``: ``viable_grid`` at a new a*, else every VIABLE_EVERY cycles) is
reused between. ``map`` is what the node pays in a cycle (that lattice when the cycle computes it,
and the first call of the map): in a cycle that
chose no new target the posterior's prediction factors are built by it (the inverse Cholesky
factor, O(P³), while the posterior is exact); ``again`` the same call best of 3 (on a machine
other runs load, a single call is slower than the best of three). The parts, best of 3: the std
on the GRID × GRID lattice, the drawing, the message. Reported per phase of the flight: while the
posterior is exact (up to exact_max transitions, the first ~75 s) and once it is sparse, beside
the learner's own cycle in the same run (the peer; its budget is 2.5 s).

Times are CPU times (time.process_time; one BLAS thread, so the process's CPU is the map's): on the
shared 2-core machine a wall clock measures the other runs as much as the map.

Run: .venv/bin/python bench/bench_model_map.py [--duration 300]
"""
import argparse
import os
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
import yaml
from threadpoolctl import threadpool_limits

from blimp_learning.bag.settings import controller_settings, load_settings
from blimp_learning.evaluation import model_map as mm
from blimp_learning.evaluation.loop import ClosedLoop
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

ROOT = Path(__file__).resolve().parents[1]


def best_of(f, k: int = 3) -> float:
    """The shortest of k CPU times of f() [ms]."""
    times = []
    for _ in range(k):
        t0 = time.process_time()
        f()
        times.append(time.process_time() - t0)
    return 1e3 * min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=300.0)
    parser.add_argument('--grid', type=int, default=mm.GRID, help=f'lattice side (default {mm.GRID})')
    parser.add_argument('--viable-grid', type=int, default=mm.VIABLE_GRID,
                        help=f'viable lattice side (default {mm.VIABLE_GRID})')
    args = parser.parse_args()
    mm.GRID = args.grid
    mm.VIABLE_GRID = args.viable_grid
    config = load_settings(ROOT / 'config/learner.yaml').learner
    size = yaml.safe_load((ROOT / 'config/learner.yaml').read_text())[
        '/**/blimp_learner_node']['ros__parameters']['model_map_size']
    from blimp_learning.ros.msgs import image_to_msg  # the node's conversion (message classes only)
    loop = ClosedLoop(Simulation(BlimpHeave.realistic(), [0.0, 0.0], 0, CommandHold([0.0], 1.0)), config,
                      controller_settings(ROOT / 'config/controller.yaml'))
    learner, rows, lattices = loop.learner, [], mm.ViableLattice()
    cycle = learner.cycle

    def timed_cycle(t):
        t0 = time.process_time()
        pub, report = cycle(t)
        wall = 1e3 * (time.process_time() - t0)
        pub_now = pub or (loop.record.publications[-1][1] if loop.record.publications else None)
        a, s = (None, None) if pub_now is None else (pub_now.a_star, pub_now.s_star)
        viable, lattice_viable, computed = None, 0.0, False
        if pub_now is not None:   # the node's viable lattice (ros/learner_node.py)
            before = lattices.grid
            t0 = time.process_time()
            viable = lattices(learner, a)
            lattice_viable = 1e3 * (time.process_time() - t0)
            computed = viable is not before

        def full():
            return image_to_msg(t, mm.model_map(learner, a, s, size, viable)[0])
        total, warm = lattice_viable + best_of(full, k=1), best_of(full)
        if learner.fitted:
            lattice = best_of(lambda: mm.relative_std(learner.model.gp, learner.model_inputs,
                                                      learner.lo, learner.hi, a))
            values = mm.relative_std(learner.model.gp, learner.model_inputs, learner.lo, learner.hi, a)[0]
        else:
            lattice, values = 0.0, np.ones((mm.GRID, mm.GRID))
        points = np.array([tr.s for tr in learner.active]) if learner.active else None
        drawing = best_of(lambda: mm.draw(values, learner.lo, learner.hi, size, points, s))
        img = mm.draw(values, learner.lo, learner.hi, size, points, s)
        message = best_of(lambda: image_to_msg(t, img))
        rows.append((t, learner.fitted, learner.sparse, len(learner.posterior), wall, total, lattice,
                     drawing, message, warm, lattice_viable, computed))
        return pub, report

    learner.cycle = timed_cycle
    with threadpool_limits(1):
        loop.run(args.duration)
    rows = np.array(rows, dtype=float)
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    load = os.getloadavg()[0]
    print(f'# bench/bench_model_map.py at {commit} ({date.today()}, 2 cores shared with other '
          f'developers\' test runs: load average {load:.1f} at the end)')
    print(f'\nmodel map of {size} x {size + mm.BAR} px, std on a {mm.GRID} x {mm.GRID} lattice, '
          f'{args.duration:.0f} s of flight, config/learner.yaml (goal: map ≤ 5 ms per cycle; CPU ms)')
    print(f'{"phase":<34}{"cycles":>7}{"map ms":>8}{"mean":>7}{"p90":>7}{"max":>7}{"again":>7}{"lattice":>9}'
          f'{"viable":>8}{"lat.":>6}{"draw":>7}{"msg":>6}{"cycle ms":>10}{"map/cycle":>11}')
    phases = [('no model yet (prior map)', rows[:, 1] == 0),
              (f'exact posterior (≤ {config.exact_max} transitions)', (rows[:, 1] == 1) & (rows[:, 2] == 0)),
              (f'sparse posterior ({config.n_inducing} inducing)', rows[:, 2] == 1)]
    for name, sel in phases:
        r = rows[sel]
        if not len(r):
            continue
        med = np.median(r, axis=0)
        ratio = np.median(r[:, 5] / r[:, 4])
        published = r[:, 11] == 1   # the cycles that computed a viable lattice
        viable = np.median(r[published, 10]) if published.any() else 0.0
        print(f'{name:<34}{len(r):>7d}{med[5]:>8.2f}{r[:, 5].mean():>7.2f}{np.percentile(r[:, 5], 90):>7.2f}'
              f'{r[:, 5].max():>7.2f}{med[9]:>7.2f}{med[6]:>9.2f}{viable:>8.2f}{int(published.sum()):>6d}'
              f'{med[7]:>7.2f}{med[8]:>6.2f}{med[4]:>10.1f}{ratio:>10.1%}')
    print('(medians over the cycles of each phase, and the mean; again: the map once more, best of 3, with\n'
          f' its factors built and the viable lattice given; viable: the {mm.VIABLE_GRID} x {mm.VIABLE_GRID} '
          'viable lattice, median over the cycles\n'
          f' that computed one (lat.: at a new a*, else every {mm.VIABLE_EVERY}); map/cycle: the map\'s '
          'time over the learner\'s cycle)')
    sys.stdout.flush()


if __name__ == '__main__':
    main()
