"""The closed loop's speed: ``blimp demo`` in simulated seconds per wall second, and the learner's
cycle time (refit + scoring + publish) against its 2.5 s budget at active sets of 50, 100, 200.

Targets (issue 6): the demo ≥ 20x real time; a cycle at 100 points ≤ 5 % of 2.5 s = 125 ms.
Peers measured in the same run: the sim node alone (the demo's ceiling) and the numpy closed
loop (the same learner and LQR without ROS). Run: .venv/bin/python bench/bench_loop.py [--quick]
"""
import dataclasses
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from blimp_learning import msgs
from blimp_learning.learner import LearnerConfig, OnlineLearner
from blimp_learning.loop import ClosedLoop
from blimp_learning.transitions import Transition
from blimp_sim.heave import BlimpHeave
from blimp_sim.simulation import CommandHold, Simulation

ROOT = Path(__file__).resolve().parents[1]
BUDGET = 2.5


def learner_config(**changes) -> LearnerConfig:
    """config/learner.yaml as a LearnerConfig (the node-only keys dropped)."""
    doc = yaml.safe_load((ROOT / 'config/learner.yaml').read_text())
    params = doc['/**/blimp_learner_node']['ros__parameters']
    names = {f.name for f in dataclasses.fields(LearnerConfig)}
    return LearnerConfig(**{**{k: v for k, v in params.items() if k in names}, **changes})


def demo_speed(duration: float, record: bool) -> float:
    """Simulated s per wall s of the real `blimp demo` (as printed in its summary)."""
    cmd = [sys.executable, '-m', 'blimp_learning.cli', 'demo', '--duration', str(duration),
           '--progress', '1e9']
    out_dir = Path('/tmp') / f'bench_loop_demo_{time.monotonic_ns()}'
    cmd += ['--output', str(out_dir)] if record else ['--no-record']
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
    found = re.search(r'\(([\d.]+)x real time\)', done.stdout)
    if found is None:
        raise RuntimeError(f'blimp demo printed no summary: {done.stderr[-2000:]}')
    return float(found.group(1))


def numpy_loop_speed(duration: float) -> float:
    """The same loop without ROS: sim, learner and LQR stepped in one Python loop."""
    model = BlimpHeave.realistic()
    loop = ClosedLoop(Simulation(model, [0.0, 0.0], 0, CommandHold([0.0], 1.0)), learner_config(seed=0),
                      np.diag([10.0, 1.0]), np.eye(1), [0.05, 0.05])
    t0 = time.perf_counter()
    loop.run(duration)
    return duration / (time.perf_counter() - t0)


def learner_with(n: int, seed: int = 0, **changes) -> OnlineLearner:
    """A fitted learner whose active set is n random transitions of the simulated blimp."""
    model = BlimpHeave.realistic()
    rng = np.random.default_rng(seed)
    config = learner_config(**{'seed': seed, 'max_active': max(400, n + 50), **changes})
    learner = OnlineLearner(config)
    X = rng.uniform(config.x_lo, config.x_hi, size=(n + 40, 3))
    S1 = model.transitions(X, rng=rng)
    trs = [Transition(0.25 * k, x[:2], x[2:], s1) for k, (x, s1) in enumerate(zip(X, S1, strict=True))]
    learner.active = trs[:n - 1]
    learner.spare = trs[n:]
    learner.spare.append(trs[n - 1])
    timed_cycle(learner, 'full', keep_size=False)   # the first fit
    return learner


def timed_cycle(learner: OnlineLearner, kind: str, keep_size: bool = True) -> dict:
    """One cycle in which a target was reached: the new point conditioned on ('add'), a warm-only
    ('warm') or a restarts ('full') refit; then scoring, linearisation, message conversion."""
    tr = learner.spare.pop()
    learner.queue = []                               # every cycle scores (the paper rule queues m)
    learner.target, learner.best, learner.reached_best = tr.x, tr, True
    learner._since_refit = 0 if kind == 'add' else learner.config.refit_every
    learner._full_fit_size = 0 if kind == 'full' else len(learner.active)
    if keep_size:
        learner.active.pop(0)
    t0 = time.perf_counter()
    pub, report = learner.cycle(1.0)
    t1 = time.perf_counter()
    msgs.target_to_msg(1.0, pub.model_seq, pub.s_star, pub.a_star)
    msgs.jacobians_to_msg(1.0, pub.model_seq, 0.25, pub.A, pub.B, pub.f)
    t2 = time.perf_counter()
    return {'total': t2 - t0, 'fit': report.fit_seconds, 'publish': t2 - t1,
            'score': t1 - t0 - report.fit_seconds}


def main(quick: bool) -> None:
    print(f'learner cycle, rule {learner_config().rule}, {learner_config().n_candidates} candidates '
          f'(budget {BUDGET} s; target at 100 points: ≤ {0.05 * BUDGET * 1e3:.0f} ms)')
    print(f'{"n":>5} {"kind":>6} {"total ms":>9} {"fit ms":>8} {"score ms":>9} {"publish ms":>11} '
          f'{"% of 2.5 s":>11}')
    rows = [(n, kind, {}) for n in (50, 100, 200) for kind in ('add', 'warm', 'full')]
    rows += [(100, 'add', {'rule': 'mi'}), (100, 'add', {'n_candidates': 2000})]
    learners = {}
    for n, kind, changes in rows:
        key = (n, tuple(sorted(changes.items())))
        if key not in learners:
            learners[key] = learner_with(n, **changes)
        runs = [timed_cycle(learners[key], kind) for _ in range(2 if quick else 5)]
        med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
        ms = {k: v * 1e3 for k, v in med.items()}
        label = ', '.join(f'{k} {v}' for k, v in changes.items())
        print(f'{n:5d} {kind:>6} {ms["total"]:9.1f} {ms["fit"]:8.1f} {ms["score"]:9.1f} '
              f'{ms["publish"]:11.2f} {100 * med["total"] / BUDGET:10.1f}%  {label}')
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
