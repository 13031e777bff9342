"""The demo at its numpy loop's speed, and against another checkout's demo, in one run.

For the same flight and seed (config/*.yaml, seed 0, 300 s by default), interleaved, each in a
fresh process of its checkout (PYTHONPATH and cwd = the checkout):

* ``blimp demo --no-record``: its printed flight wall (graph built, python-control imported:
  start-up excluded) and the whole process's wall (exec to exit);
* the numpy closed loop of the same flight (``experiments.settings.flight_loop``: the same sim,
  learner and LQR without ROS), python-control imported before the clock starts.

Printed: per round and as medians, demo ÷ numpy loop (target ≤ 1.2, issue 24; also in CPU seconds,
the process's over the flight, which the other runs on a shared machine disturb less) and, with
``--base DIR`` (a worktree of the previous main), that demo's wall ÷ this one's (target ≥ 2) and
whether the two print the same summary figures (the wall-clock parts removed).
Run: .venv/bin/python bench/bench_demo.py [--duration 300] [--rounds 3] [--base /tmp/speed-base]
"""
import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# The flight's CPU seconds (an older checkout, as a base, prints none).
WALL = re.compile(r'in ([\d.]+) wall s \(([\d.]+)x real time(?:, ([\d.]+) CPU s)?\), config \S+;')


def environment(tree: Path) -> dict:
    path = os.pathsep.join(filter(None, [str(tree), os.environ.get('PYTHONPATH')]))   # the tree first
    return dict(os.environ, PYTHONPATH=path)


def demo(tree: Path, duration: float, seed: int) -> dict:
    """`blimp demo --no-record` of ``tree``: flight wall, process wall, its summary figures."""
    cmd = [sys.executable, '-m', 'blimp_learning.apps.cli', 'demo', '--duration', str(duration),
           '--seed', str(seed), '--no-record']
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=tree, env=environment(tree), capture_output=True, text=True, check=True)
    process = time.perf_counter() - t0
    lines = [line for line in done.stdout.splitlines() if line.startswith(('summary:', 'learning in'))]
    found = WALL.search(lines[0]) if lines else None
    if found is None:
        raise RuntimeError(f'{tree}: blimp demo printed no summary: {done.stderr[-2000:]}')
    figures = [WALL.sub('', line) for line in lines]
    cpu = float(found.group(3)) if found.group(3) else float('nan')
    return {'wall': float(found.group(1)), 'cpu': cpu, 'process': process, 'figures': figures}


def numpy_loop(tree: Path, duration: float, seed: int) -> dict:
    """The numpy closed loop of the same flight in a process of ``tree``."""
    cmd = [sys.executable, str(Path(__file__).resolve()), '--child', '--duration', str(duration),
           '--seed', str(seed)]
    done = subprocess.run(cmd, cwd=tree, env=environment(tree), capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def child(duration: float, seed: int) -> None:
    import control  # noqa: F401 -- imported before the clock, as the demo's graph does

    from blimp_learning.apps.experiments.settings import flight_loop
    loop = flight_loop(seed, {})
    t0, c0 = time.perf_counter(), time.process_time()
    loop.run(duration)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rows = np.array([(t, p.model_seq, *p.s_star, *p.a_star, *np.ravel(p.A), *np.ravel(p.B), *p.f)
                     for t, p in loop.record.publications])
    print(json.dumps({'wall': wall, 'cpu': cpu, 'targets': hashlib.sha256(rows.tobytes()).hexdigest()[:16]}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=300.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--base', default=None, help='another checkout (the previous main) to measure too')
    parser.add_argument('--child', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(args.duration, args.seed)
    base = Path(args.base).resolve() if args.base else None
    print(f'{args.duration:.0f} simulated s, seed {args.seed}, {args.rounds} rounds; this checkout {ROOT}'
          + (f', base {base}' if base else ''), flush=True)
    runs = []
    for k in range(args.rounds):
        r = {'numpy': numpy_loop(ROOT, args.duration, args.seed),
             'demo': demo(ROOT, args.duration, args.seed)}
        if base:
            r['base demo'] = demo(base, args.duration, args.seed)
            r['base numpy'] = numpy_loop(base, args.duration, args.seed)
        runs.append(r)
        line = (f'round {k + 1}: numpy loop {r["numpy"]["wall"]:.1f} s, demo {r["demo"]["wall"]:.1f} s '
                f'(process {r["demo"]["process"]:.1f} s): demo / numpy '
                f'{r["demo"]["wall"] / r["numpy"]["wall"]:.2f} (CPU {r["demo"]["cpu"]:.1f} / '
                f'{r["numpy"]["cpu"]:.1f} s: {r["demo"]["cpu"] / r["numpy"]["cpu"]:.2f})')
        if base:
            line += (f'; base demo {r["base demo"]["wall"]:.1f} s '
                     f'(process {r["base demo"]["process"]:.1f} s), '
                     f'base numpy loop {r["base numpy"]["wall"]:.1f} s: base demo / demo '
                     f'{r["base demo"]["wall"] / r["demo"]["wall"]:.2f}')
        print(line, flush=True)

    def median(key, field='wall'):
        return float(np.median([r[key][field] for r in runs]))

    def ratio(a, b, field='wall'):
        return float(np.median([r[a][field] / r[b][field] for r in runs]))
    print(f'\nmedians over {args.rounds} rounds (wall s):')
    print(f'  numpy loop {median("numpy"):.1f}, demo flight {median("demo"):.1f}, '
          f'demo process {median("demo", "process"):.1f}')
    print(f'  demo / numpy loop (same flight, seed): {ratio("demo", "numpy"):.2f}   (target ≤ 1.2); '
          f'in CPU s {ratio("demo", "numpy", "cpu"):.2f}')
    same_targets = len({r['numpy']['targets'] for r in runs}) == 1
    print(f'  numpy loop targets identical in every round: {same_targets}')
    if base:
        print(f'  base: numpy loop {median("base numpy"):.1f}, demo flight {median("base demo"):.1f}, '
              f'demo process {median("base demo", "process"):.1f}')
        print(f'  base demo / demo: flight {ratio("base demo", "demo"):.2f} (target ≥ 2), '
              f'process {ratio("base demo", "demo", "process"):.2f}; base numpy / numpy '
              f'{ratio("base numpy", "numpy"):.2f}')
        same = all(r['demo']['figures'] == r['base demo']['figures'] for r in runs)
        print(f'  the same summary figures as the base demo: {same}; numpy loop targets as the base\'s: '
              f'{all(r["numpy"]["targets"] == r["base numpy"]["targets"] for r in runs)}')
        print('  ' + '\n  '.join(runs[0]['demo']['figures']))


if __name__ == '__main__':
    main()
