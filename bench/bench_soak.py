"""Soak: the closed loop (sim, learner, LQR controller, recorder: the real nodes of `blimp demo`)
for 2 simulated hours. Prints the resident memory over time and at its peak, the learner's
cycle-time percentiles against its 2.5 s budget, the active-set and buffer sizes against their
caps, and every counter of rejections and fallbacks; fails (exit 1) if a node raised, a command
left [-1, 1] or the buffer passed its cap.

Run: .venv/bin/python bench/bench_soak.py [--hours 2] [--record DIR]
"""
import argparse
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def rss_mib() -> float:
    """Current resident set size of this process."""
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2**20


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hours', type=float, default=2.0, help='simulated hours')
    parser.add_argument('--record', default=None, help='bag directory (default: no recorder)')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from blimp_learning.demo import CONFIG, build_graph

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = build_graph(context, CONFIG, args.record and Path(args.record), args.seed)
    sim, learner, controller = nodes[:3]
    cycle_wall = []
    core_cycle = learner.learner.cycle

    def timed(t):   # instrumentation of the bench only: the wall time of each learner cycle
        t0 = time.perf_counter()
        try:
            return core_cycle(t)
        finally:
            cycle_wall.append((len(learner.learner.active), time.perf_counter() - t0))

    learner.learner.cycle = timed
    commands = []
    controller.create_subscription(Float64MultiArray,
                                   '/blimp/motor_cmd', lambda m: commands.append(m.data[0]), 10)
    for node in nodes:
        executor.add_node(node)
    duration = args.hours * 3600.0
    wall0, next_report = time.monotonic(), 0.0
    memory = []
    print(f'soak: {duration:.0f} simulated s, rule {learner.config.rule}, caps: active '
          f'{learner.learner.config.max_active}, buffer {learner.learner.config.buffer_size}', flush=True)
    try:
        while sim.sim.t < duration:
            executor.spin_once(timeout_sec=0.05)
            if sim.sim.t >= next_report:
                memory.append((sim.sim.t, rss_mib()))
                bag = _size(args.record) if args.record else '-'
                print(f't={sim.sim.t / 60:6.1f} min  wall {time.monotonic() - wall0:6.0f} s  RSS '
                      f'{memory[-1][1]:6.1f} MiB  active {len(learner.learner.active):3d}  buffer '
                      f'{len(learner.learner.buffer):5d}  bag {bag}', flush=True)
                next_report += 600.0
    finally:
        wall = time.monotonic() - wall0
        if args.record:
            nodes[-1].close_bag()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
    memory.append((sim.sim.t, rss_mib()))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    n, c = np.array(cycle_wall).T
    print(f'\n{sim.sim.t:.0f} simulated s in {wall:.0f} wall s ({sim.sim.t / wall:.1f}x real time)')
    print(f'RSS: peak {peak:.1f} MiB; at 10 min {memory[1][1] if len(memory) > 1 else memory[0][1]:.1f} MiB, '
          f'at the end {memory[-1][1]:.1f} MiB')
    print(f'learner cycles {len(c)}: wall time p50 {np.percentile(c, 50) * 1e3:.1f} ms, p95 '
          f'{np.percentile(c, 95) * 1e3:.1f} ms, p99 {np.percentile(c, 99) * 1e3:.1f} ms, max '
          f'{c.max() * 1e3:.1f} ms (at {int(n[np.argmax(c)])} points); over the 2.5 s budget: '
          f'{int(np.sum(c > 2.5))}')
    for lo, hi in ((0, 50), (50, 100), (100, 150), (150, 10**9)):
        sel = (n >= lo) & (n < hi)
        if sel.any():
            print(f'  active {lo:3d}-{min(hi, 999):3d}: {sel.sum():5d} cycles, p95 '
                  f'{np.percentile(c[sel], 95) * 1e3:8.1f} ms, max {c[sel].max() * 1e3:8.1f} ms')
    counts = dict(learner.learner.counts)
    print(f'learner counts {counts}; pairing rejected {dict(learner.pairer.rejected)}')
    print(f'controller counts {dict(controller.counts)}')
    commands = np.array(commands)
    bad = []
    if not np.all(np.isfinite(commands)) or np.any(np.abs(commands) > 1):
        bad.append('a command outside [-1, 1]')
    if len(learner.learner.buffer) > learner.learner.config.buffer_size:
        bad.append('the buffer passed its cap')
    if counts.get('cycle_failed', 0):
        bad.append(f'{counts["cycle_failed"]} learner cycles raised')
    print(f'commands {len(commands)}, range [{commands.min():.3f}, {commands.max():.3f}]')
    print('FAIL: ' + '; '.join(bad) if bad else 'OK: bounded, finite, nothing raised')
    return 1 if bad else 0


def _size(path) -> str:
    total = sum(p.stat().st_size for p in Path(path).glob('*') if p.is_file())
    return f'{total / 2**20:.1f} MiB'


if __name__ == '__main__':
    sys.exit(main())
