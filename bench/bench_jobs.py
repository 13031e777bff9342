"""`blimp experiment online --jobs 2` against `--jobs 1`: wall time and identical runs.csv, in one run.

The whole command as a user runs it (start-up, every flight through the nodes, the report),
``--seeds 4`` with the default rules (paper, random: 8 flights of 300 s), alternately with one
and two jobs. Target (issue 24): ≥ 1.7x faster with two jobs on this 2-core machine, runs.csv
byte-identical. Run: .venv/bin/python bench/bench_jobs.py [--seeds 4] [--duration 300] [--rounds 1]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def experiment(jobs: int, seeds: int, duration: float, out: Path, backend: str) -> float:
    cmd = [sys.executable, '-m', 'blimp_learning.apps.cli', 'experiment', 'online', '--seeds', str(seeds),
           '--duration', str(duration), '--jobs', str(jobs), '--backend', backend, '--out', str(out)]
    t0 = time.perf_counter()
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get('PYTHONPATH')]))   # this checkout first
    subprocess.run(cmd, cwd=ROOT, env=dict(os.environ, PYTHONPATH=path), check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--duration', type=float, default=300.0)
    parser.add_argument('--rounds', type=int, default=1)
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--backend', default='local')
    args = parser.parse_args()
    print(f'blimp experiment online --seeds {args.seeds} --duration {args.duration:.0f} '
          f'(rules paper, random), --jobs 1 against --jobs {args.jobs} --backend {args.backend}', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            one = experiment(1, args.seeds, args.duration, Path(tmp) / f'1_{k}', 'local')
            many = experiment(args.jobs, args.seeds, args.duration, Path(tmp) / f'n_{k}', args.backend)
            csv = [(Path(tmp) / f'{j}_{k}' / 'runs.csv').read_bytes() for j in ('1', 'n')]
            print(f'round {k + 1}: --jobs 1 {one:.1f} s, --jobs {args.jobs} {many:.1f} s: '
                  f'{one / many:.2f}x faster; runs.csv identical: {csv[0] == csv[1]}', flush=True)


if __name__ == '__main__':
    main()
