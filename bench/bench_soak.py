"""Soak: the closed loop (sim, learner, LQR controller, recorder: the real nodes of `blimp demo`)
for 2 simulated hours, optionally with a fast lift leak. Prints the resident memory over time and
at its peak, the learner's cycle-time percentiles against its 2.5 s budget, the active-set and
buffer sizes against their caps, every counter of rejections and fallbacks, and, every minute, the
published model's error on the blimp's dynamics of that moment (its current lift) beside the
nominal model's, averaged per 10-minute window. ``--compare`` runs the same flight again with no
forgetting (the posterior's window = the whole buffer). Fails (exit 1) if a node raised, a command
left [-1, 1] or the buffer passed its cap. ``--seeds N`` flies seeds --seed … --seed + N − 1,
``--jobs J`` J of those flights at once (a process pool, each flight in a fresh process and on
its own ROS domain; each flight's report is printed whole, in order, its peak RSS its own).

Run: .venv/bin/python bench/bench_soak.py [--hours 2] [--leak -1.5e-5] [--compare] [--record DIR]
     [--seed 0] [--seeds 1] [--jobs 1]
"""
import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
WINDOW_S = 600.0   # error windows of the report
SCORE_S = 60.0     # the model is scored this often


def rss_mib() -> float:
    """Current resident set size of this process."""
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2**20


def config_dir(base: Path, out: Path, sim: dict, learner: dict) -> Path:
    """A copy of the config folder with these sim and learner parameters changed."""
    for f in base.glob('*.yaml'):
        doc = yaml.safe_load(f.read_text())
        changes = {'sim.yaml': sim, 'learner.yaml': learner}.get(f.name, {})
        for node in doc.values():
            node['ros__parameters'].update(changes)
        (out / f.name).write_text(yaml.safe_dump(doc))
    return out


def soak(cfg: Path, hours: float, record, seed: int) -> dict:
    """One soak run; what it measured."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from blimp_learning.evaluation.flight import FlightLog
    from blimp_learning.evaluation.loop import held_out_set, nominal_rmse, rmse
    from blimp_learning.ros.graph import build_graph

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = build_graph(context, cfg, record and Path(record), seed)
    sim, learner, controller = nodes[:3]
    core = learner.learner
    cycle_wall = []
    core_cycle = core.cycle

    def timed(t):   # instrumentation of the bench only: the wall time of each learner cycle
        t0 = time.perf_counter()
        try:
            return core_cycle(t)
        finally:
            cycle_wall.append((len(core.active), time.perf_counter() - t0))

    core.cycle = timed
    commands = []
    controller.create_subscription(Float64MultiArray, 'blimp/motor_cmd',
                                   lambda m: commands.append(m.data[0]), 10)
    for node in nodes:
        executor.add_node(node)
    duration = hours * 3600.0
    wall0, next_report, next_score = time.monotonic(), 0.0, SCORE_S
    memory, errors, log = [], [], FlightLog(sim.sim)
    print(f'soak: {duration:.0f} simulated s, rule {learner.config.rule}, window {core.config.window}, '
          f'caps: active {core.config.max_active}, buffer {core.config.buffer_size}, lift drift '
          f'{sim.sim.model.L0_rate:g} N/s', flush=True)
    try:
        while sim.sim.t < duration:
            executor.spin_once(timeout_sec=0.05)
            log.record()
            if sim.sim.t >= next_score:
                next_score += SCORE_S
                test = held_out_set(sim.sim.model, 300, seed=4321)   # the dynamics of this moment
                err = rmse(core.model, *test) if core.fitted else np.full(2, np.nan)
                errors.append((sim.sim.t, *err, *nominal_rmse(core.config, *test)))
            if sim.sim.t >= next_report:
                memory.append((sim.sim.t, rss_mib()))
                bag = _size(record) if record else '-'
                print(f't={sim.sim.t / 60:6.1f} min  wall {time.monotonic() - wall0:6.0f} s  RSS '
                      f'{memory[-1][1]:6.1f} MiB  active {len(core.active):3d}  buffer '
                      f'{len(core.buffer):5d}  posterior {len(core.posterior):5d}  '
                      f'L0 {sim.sim.model.L0:+.4f} N  bag {bag}', flush=True)
                next_report += WINDOW_S
    finally:
        wall = time.monotonic() - wall0
        if record:
            nodes[-1].close_bag()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
    memory.append((sim.sim.t, rss_mib()))
    flight = log.summary(core, controller.config, controller.tracker)
    return dict(t=sim.sim.t, flight=flight, wall=wall, memory=memory,
                peak=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,   # of this process
                cycles=np.array(cycle_wall), errors=np.array(errors),
                counts=dict(core.counts), rejected=dict(learner.pairer.rejected),
                controller=dict(controller.counts), commands=np.array(commands), buffer=len(core.buffer),
                cap=core.config.buffer_size)


def report(r: dict, label: str) -> list:
    """Print one run's figures; the problems found."""
    peak = r['peak']
    n, c = r['cycles'].T
    mem = r['memory']
    print(f'\n== {label}: {r["t"]:.0f} simulated s in {r["wall"]:.0f} wall s '
          f'({r["t"] / r["wall"]:.1f}x real time)')
    at_10 = mem[1][1] if len(mem) > 1 else mem[0][1]
    print(f'RSS: peak of the process {peak:.1f} MiB; at 10 min {at_10:.1f} MiB, '
          f'at the end {mem[-1][1]:.1f} MiB')
    p99 = np.percentile(c, 99)
    print(f'learner cycles {len(c)}: wall time mean {c.mean() * 1e3:.1f} ms, p95 '
          f'{np.percentile(c, 95) * 1e3:.1f} ms, p99 {p99 * 1e3:.1f} ms ({100 * p99 / 2.5:.1f} % of 2.5 s), '
          f'max {c.max() * 1e3:.1f} ms (at {int(n[np.argmax(c)])} points); over the 2.5 s budget: '
          f'{int(np.sum(c > 2.5))}')
    e = r['errors']
    print(f'{"window [min]":>13} {"h [mm]":>8} {"nominal":>8} {"ratio":>6} {"ḣ [mm/s]":>9} {"nominal":>8} '
          f'{"ratio":>6}')
    windows = []
    for lo in np.arange(0.0, r['t'], WINDOW_S):
        sel = (e[:, 0] > lo) & (e[:, 0] <= lo + WINDOW_S)
        if sel.any():
            m = np.nanmean(e[sel, 1:], axis=0) * 1e3
            windows.append((lo, *m))
            print(f'{lo / 60:5.0f}-{(lo + WINDOW_S) / 60:<7.0f} {m[0]:8.2f} {m[2]:8.2f} {m[0] / m[2]:6.2f} '
                  f'{m[1]:9.2f} {m[3]:8.2f} {m[1] / m[3]:6.2f}')
    print(f'flight: {r["flight"].line()}')
    print(f'learner counts {r["counts"]}; pairing rejected {r["rejected"]}')
    print(f'controller counts {r["controller"]}')
    cmd = r['commands']
    bad = []
    if not np.all(np.isfinite(cmd)) or np.any(np.abs(cmd) > 1):
        bad.append('a command outside [-1, 1]')
    if r['buffer'] > r['cap']:
        bad.append('the buffer passed its cap')
    if r['counts'].get('cycle_failed', 0):
        bad.append(f'{r["counts"]["cycle_failed"]} learner cycles raised')
    print(f'commands {len(cmd)}, range [{cmd.min():.3f}, {cmd.max():.3f}]')
    w = np.array(windows)
    if len(w) >= 3:
        last, second = w[-1], w[1]
        print(f'ḣ error, last window / 10-20 min: {last[2] / second[2]:.2f}; / nominal: '
              f'{last[2] / last[4]:.2f}; h worse than nominal in {int(np.sum(w[:, 1] > w[:, 3]))} of '
              f'{len(w)} windows')
    return bad


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hours', type=float, default=2.0, help='simulated hours')
    parser.add_argument('--leak', type=float, default=None,
                        help='lift drift L0_rate [N/s] (default: config/sim.yaml)')
    parser.add_argument('--compare', action='store_true', help='also fly without forgetting')
    parser.add_argument('--record', default=None,
                        help='bag directory (default: no recorder; with --seeds > 1, DIR/seed_S)')
    parser.add_argument('--seed', type=int, default=0, help='the first seed')
    parser.add_argument('--seeds', type=int, default=1, help='seeds --seed ... --seed + N - 1')
    parser.add_argument('--jobs', type=int, default=1, help='flights at once (process pool)')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    from blimp_learning.apps.experiments.parallel import run_flights
    from blimp_learning.bag.settings import node_config
    from blimp_learning.share import config_dir as _config_dir
    CONFIG = _config_dir()
    sim = {} if args.leak is None else {'L0_rate': args.leak}
    bad = []
    with tempfile.TemporaryDirectory() as tmp:
        variants = [('with forgetting (config/learner.yaml)', {}, True)]
        if args.compare:
            cap = node_config(Path(CONFIG) / 'learner.yaml', 'blimp_learner_node').buffer_size
            variants.append(('without forgetting (window = buffer)', {'window': cap}, False))
        flights, tasks = [], []
        for seed in range(args.seed, args.seed + args.seeds):
            for k, (label, learner, recorded) in enumerate(variants):
                out = Path(tmp) / f'{seed}_{k}'
                out.mkdir()
                record = args.record and recorded and (
                    args.record if args.seeds == 1 else str(Path(args.record) / f'seed_{seed}'))
                flights.append((seed, label))
                tasks.append((config_dir(Path(CONFIG), out, sim, learner), args.hours, record, seed))
        done = run_flights(soak, tasks, args.jobs, capture=args.jobs > 1, fresh_process=args.jobs > 1,
                           label=lambda i, r: f'seed {flights[i][0]} {flights[i][1]}: {r["t"]:.0f} s flown')
        for (seed, label), (r, _, printed) in zip(flights, done, strict=True):
            if args.seeds > 1:
                print(f'\n## seed {seed}')
            print(printed, end='')
            bad += [f'seed {seed} {label}: {b}' for b in report(r, label)]
    print('FAIL: ' + '; '.join(bad) if bad else '\nOK: bounded, finite, nothing raised')
    return 1 if bad else 0


def _size(path) -> str:
    total = sum(p.stat().st_size for p in Path(path).glob('*') if p.is_file())
    return f'{total / 2**20:.1f} MiB'


if __name__ == '__main__':
    sys.exit(main())
