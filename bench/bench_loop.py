"""The closed loop's speed: ``blimp demo`` in simulated seconds per wall second, and the learner's
cycle time against its 2.5 s budget in flight, with every transition in the posterior.

Targets (issues 6, 12): the demo ≥ 20x real time; learner cycles at 800 s and over 2 h of flight
(buffer 20000): mean ≤ 5 % of 2.5 s, p99 ≤ 40 %, memory bounded; the sparse posterior within
5 % RMSE of exact conditioning on the same data; the update cost per transition. Peers measured
in the same run: the sim node alone (the demo's ceiling), the numpy closed loop (the same
learner and LQR without ROS), exact conditioning. Run: .venv/bin/python bench/bench_loop.py [--quick]
"""
import copy
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from blimp_learning.bag.settings import controller_settings, load_settings, with_changes
from blimp_learning.evaluation.loop import ClosedLoop, held_out_set, rmse
from blimp_learning.online.config import LearnerConfig
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

ROOT = Path(__file__).resolve().parents[1]
BUDGET = 2.5


def learner_config(**changes) -> LearnerConfig:
    """config/learner.yaml as a LearnerConfig, read as the learner node reads it, with changes."""
    return with_changes(load_settings(ROOT / 'config/learner.yaml').learner, **changes)


def demo_speed(duration: float, record: bool) -> float:
    """Simulated s per wall s of the real `blimp demo` (as printed in its summary)."""
    cmd = [sys.executable, '-m', 'blimp_learning.apps.cli', 'demo', '--duration', str(duration),
           '--progress', '1e9']
    out_dir = Path('/tmp') / f'bench_loop_demo_{time.monotonic_ns()}'
    cmd += ['--output', str(out_dir)] if record else ['--no-record']
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
    found = re.search(r'\(([\d.]+)x real time\)', done.stdout)
    if found is None:
        raise RuntimeError(f'blimp demo printed no summary: {done.stderr[-2000:]}')
    return float(found.group(1))


def closed_loop(seed: int = 0, **changes) -> ClosedLoop:
    """The numpy closed loop with config/learner.yaml, its learner's cycles timed in wall seconds."""
    model = BlimpHeave.realistic()
    loop = ClosedLoop(Simulation(model, [0.0, 0.0], seed, CommandHold([0.0], 1.0)),
                      learner_config(seed=seed, **changes),
                      controller_settings(ROOT / 'config/controller.yaml'))
    loop.cycle_wall = []
    core = loop.learner.cycle

    def timed(t):
        t0 = time.perf_counter()
        try:
            return core(t)
        finally:
            loop.cycle_wall.append(time.perf_counter() - t0)
    loop.learner.cycle = timed
    return loop


def numpy_loop_speed(duration: float) -> float:
    """The same loop without ROS: sim, learner and LQR stepped in one Python loop."""
    loop = closed_loop()
    t0 = time.perf_counter()
    loop.run(duration)
    return duration / (time.perf_counter() - t0)


def rss_mib() -> float:
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2**20


def cycles_in_flight(hours: float, marks) -> tuple:
    """Fly ``hours``; cycle-time figures over each (start, end) flight-time span of ``marks``."""
    loop = closed_loop()
    out = []
    for start, end in marks:
        loop.run(start - loop.sim.t)
        k0, m0 = len(loop.cycle_wall), rss_mib()
        loop.run(end - loop.sim.t)
        w = np.array(loop.cycle_wall[k0:])
        out.append((start, end, w.mean(), np.percentile(w, 99), w.max(), len(loop.learner.buffer),
                    len(loop.learner.posterior), m0, rss_mib()))
    return out, loop


def transition_arrays(transitions) -> tuple:
    """(S (N, n), A (N, m), S' (N, n)) of a non-empty sequence of transitions."""
    return tuple(np.stack([getattr(tr, name) for tr in transitions]) for name in ('s', 'a', 's_next'))


def sparse_vs_exact(loop: ClosedLoop) -> tuple:
    """RMSE of the learner's posterior and of exact conditioning on the same transitions and params."""
    learner = loop.learner
    X, S1 = held_out_set(loop.sim.model, 500, seed=77)
    ref = copy.deepcopy(learner.model)
    rows = transition_arrays(learner.posterior)
    t0 = time.perf_counter()
    ref.condition(*rows)
    t_exact = time.perf_counter() - t0
    ref.gp_weight = learner.model.gp_weight
    t0 = time.perf_counter()
    learner.model.condition(*rows, inducing=learner.model.gp.inducing_inputs)
    t_sparse = time.perf_counter() - t0
    return rmse(learner.model, X, S1), rmse(ref, X, S1), t_sparse, t_exact, len(rows[0])


def update_costs(loop: ClosedLoop, repeats: int = 200) -> dict:
    """Seconds per transition added and forgotten, per inducing input moved, per rebuild."""
    gp = loop.learner.model.gp
    model = loop.learner.model
    S, A, S1 = transition_arrays(loop.learner.posterior)
    out = {}
    t0 = time.perf_counter()
    for k in range(repeats):
        model.add(S[k:k + 1], A[k:k + 1], S1[k:k + 1])
    out['add one transition'] = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    for k in range(repeats):
        model.forget(S[k:k + 1], A[k:k + 1], S1[k:k + 1])
    out['forget one transition'] = (time.perf_counter() - t0) / repeats
    Z = gp.inducing_inputs
    moved = Z.copy()
    moved[0] = np.r_[S[-1], A[-1]]
    t0 = time.perf_counter()
    model.set_inducing(moved, S, A, S1)
    out[f'move one inducing input ({len(S)} transitions)'] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model.condition(S, A, S1, inducing=Z)
    out[f'rebuild ({len(S)} transitions, {len(Z)} inducing inputs)'] = time.perf_counter() - t0
    return out


def main(quick: bool) -> None:
    c = learner_config()
    print(f'learner cycles in flight: rule {c.rule}, {c.n_candidates} candidates, window {c.window}, '
          f'max_active {c.max_active}, buffer {c.buffer_size} (budget {BUDGET} s: mean ≤ '
          f'{0.05 * BUDGET * 1e3:.0f} ms, p99 ≤ {0.4 * BUDGET * 1e3:.0f} ms)')
    marks = [(0.0, 300.0), (300.0, 1200.0)] if quick else [(0.0, 800.0), (6000.0, 7200.0)]
    with threadpool_limits(1):
        spans, loop = cycles_in_flight(marks[-1][1] / 3600.0, marks)
    print(f'{"flight [s]":>14} {"mean ms":>8} {"% 2.5 s":>8} {"p99 ms":>8} {"% 2.5 s":>8} {"max ms":>8} '
          f'{"buffer":>7} {"posterior":>9} {"RSS MiB":>14}')
    for start, end, mean, p99, mx, buf, post, m0, m1 in spans:
        print(f'{start:6.0f}-{end:<7.0f} {mean * 1e3:8.1f} {100 * mean / BUDGET:7.2f}% {p99 * 1e3:8.1f} '
              f'{100 * p99 / BUDGET:7.1f}% {mx * 1e3:8.0f} {buf:7d} {post:9d} {m0:6.0f} → {m1:5.0f}')
    with threadpool_limits(1):
        sparse, exact, t_sparse, t_exact, n = sparse_vs_exact(loop)
        costs = update_costs(loop)
    diff = 100 * (sparse / exact - 1)
    print(f'\nsparse vs exact on the same {n} transitions and hyperparameters (500 noise-free points): '
          f'RMSE h {sparse[0]:.5f} vs {exact[0]:.5f} m ({diff[0]:+.1f} %), ḣ {sparse[1]:.5f} vs '
          f'{exact[1]:.5f} m/s ({diff[1]:+.1f} %); conditioning {t_sparse * 1e3:.0f} ms sparse, '
          f'{t_exact * 1e3:.0f} ms exact (peer), {t_exact / t_sparse:.1f}x')
    for name, sec in costs.items():
        print(f'{name:52s} {sec * 1e3:9.3f} ms')
    duration = 60.0 if quick else 300.0
    print(f'\nclosed loop, {duration:.0f} simulated s (target ≥ 20x real time)')
    sys.path.insert(0, str(ROOT / 'bench'))
    from bench_sim import bench_node
    ceiling, _ = bench_node(duration, real_time_factor=0.0, publish_clock=True)
    plain = numpy_loop_speed(duration)
    for name, speed in (('blimp demo --no-record', demo_speed(duration, record=False)),
                        ('blimp demo (recording)', demo_speed(duration, record=True)),
                        ('numpy loop, no ROS (peer)', plain),
                        ('sim node alone (ceiling)', ceiling)):
        print(f'{name:28s} {speed:7.1f}x real time   {speed / plain:5.2f} of the numpy loop')


if __name__ == '__main__':
    main('--quick' in sys.argv)
