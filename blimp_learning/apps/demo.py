"""`blimp demo`: the simulated closed loop — sim, learner, controller, recorder in one process.

The graph of ``ros.graph.LockstepGraph``: a run is reproducible from its seed.
Prints progress (active-set size, RMSE on a held-out simulated
test set, best information gain) every few simulated seconds, then a summary, the bag's path,
a PNG learning curve and a PNG of the last model map (the learner's topic, drawn by the same
function). With ``--foxglove`` the running loop is served to the Foxglove app
(``ros.foxglove_live``), paced to real time unless ``--pace`` says otherwise.
"""
import argparse
import os
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from blimp_learning.evaluation.flight import FlightLog
from blimp_learning.evaluation.goal_metrics import parse_goals, schedule_metrics
from blimp_learning.evaluation.model_map import model_map, write_png
from blimp_learning.evaluation.plots import HEAVE_OUTPUTS, learning_curve
from blimp_learning.online.reports import gain_text
from blimp_learning.share import config_dir

STALL_SECONDS = 120.0
CONFIG = config_dir()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `blimp demo`."""
    parser.add_argument('--duration', type=float, default=300.0,
                        help='simulated seconds to run (default 300: the height error settles)')
    parser.add_argument('--rule', default=None, help='selection rule (default: config/learner.yaml)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the sim noise and the learner')
    parser.add_argument('--config-dir', default=str(CONFIG), help='folder with the node YAML files')
    parser.add_argument('--output', default=None,
                        help='bag directory (default bags/demo_<time>); the PNG goes beside it')
    parser.add_argument('--progress', type=float, default=20.0, help='simulated seconds between lines')
    parser.add_argument('--no-record', action='store_true', help='run without the recorder')
    parser.add_argument('--foxglove', type=int, nargs='?', const=8765, default=None, metavar='PORT',
                        help='serve the topics live to the Foxglove app on ws://127.0.0.1:PORT (default '
                             '8765; 0: any free port) with foxglove-sdk (the optional extra)')
    parser.add_argument('--pace', type=float, default=None,
                        help='simulated s per wall s at most (default: full speed; 1 with --foxglove)')
    parser.add_argument('--goals', type=_goals, default=None, metavar='T:H,...',
                        help='goal heights H [m] at flight times T [s] on blimp/goal (nan: cancel), e.g. '
                             '300:0.5,360:-0.5,420:0,480:0.8; the summary gives each goal\'s rise time, '
                             'overshoot, steady-state and RMS error')
    parser.add_argument('--visible', action='store_true',
                        help='let other processes on this host see the topics (default: in-process '
                             'only, so that two demos at once never hear each other)')


def _goals(text: str) -> list:
    try:
        return parse_goals(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def plot_curve(path: Path, t, active, err, title: str) -> None:
    """Height and speed RMSE against active-set size (the paper's Fig. 4 layout)."""
    err = np.asarray(err)
    learning_curve(path, lambda ax, j: ax.plot(active, err[:, j], 'o-'), 'active-set size',
                   [f'RMSE of next {name}' for name in HEAVE_OUTPUTS], title, legend='none', figsize=(9, 3.5))


def run(args) -> int:
    """Run the demo; 0 on success."""
    # Measured: two demos on one domain with LOCALHOST discovery pair each other's states.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST' if args.visible else 'OFF'
    from blimp_learning.bag.writer import BagWriteError
    from blimp_learning.evaluation.loop import (
        FLIGHT_TEST_SEED,
        FLIGHT_TEST_SIZE,
        flight_checkpoints,
        held_out_set,
        nominal_rmse,
        rmse,
    )
    from blimp_learning.ros.graph import LockstepGraph
    from blimp_learning.ros.parameters import ConfigError
    from blimp_sim.model import ModelError

    config_dir = Path(args.config_dir)
    stamp = datetime.now().strftime('%Y%m%d_%H%M%S')
    bag_dir = None if args.no_record else Path(args.output or f'bags/demo_{stamp}')
    overridden = []
    try:
        graph = LockstepGraph(config_dir, bag_dir, args.seed, args.rule, overridden)
    except (ConfigError, ModelError, ValueError, OSError, BagWriteError) as exc:
        print(f'blimp demo: {exc}', file=sys.stderr)
        return 1
    with graph:
        for line in overridden:
            print(f'blimp demo: overriding {line} (lockstep sim-time run)', file=sys.stderr)
        pace = args.pace if args.pace is not None else (1.0 if args.foxglove is not None else 0.0)
        if args.foxglove is not None:
            try:
                from blimp_learning.ros.foxglove_live import attach
                live = attach(graph, args.foxglove)
            except (ImportError, RuntimeError) as exc:   # RuntimeError: the port is taken
                print(f'blimp demo: --foxglove: {exc}', file=sys.stderr)
                return 1
            print(f'blimp demo: foxglove: ws://127.0.0.1:{live.port} (Foxglove app: Open connection, '
                  f'layout {CONFIG / "foxglove" / "blimp_layout.json"})', file=sys.stderr)
        sim, learner, ctrl = graph.sim, graph.learner, graph.controller
        core = learner.learner
        ns = core.n_states
        checkpoints, flight = flight_checkpoints(args.duration), []
        t0 = sim.sim.t
        t_end = sim.sim.t + args.duration
        next_print = sim.sim.t + args.progress
        wall0, cpu0 = time.monotonic(), time.process_time()
        curve = []
        print(f'blimp demo: {args.duration:.0f} simulated s, config {config_dir}, rule '
              f'{learner.config.rule}, bag {bag_dir or "(none)"}', file=sys.stderr)
        last_t, last_progress = sim.sim.t, time.monotonic()
        log = FlightLog(sim.sim)
        goals, times = list(args.goals or []), []   # (T, H) still to send; flight time of each logged h
        if goals:
            from blimp_learning.ros.goal_publisher import attach as goal_publisher
            operator = goal_publisher(graph)
        while sim.sim.t < t_end + 3.0 and graph.ok():   # a little past the end
            graph.spin_once()
            while pace > 0 and sim.sim.t - t0 > pace * (time.monotonic() - wall0):
                time.sleep(0.01)
            if sim.failed:
                print(f'blimp demo: sim.yaml: {sim.failure}', file=sys.stderr)
                return 1
            if log.record():
                last_t, last_progress = sim.sim.t, time.monotonic()
                times.append(sim.sim.t - t0)
                if goals and sim.sim.t - t0 >= goals[0][0]:
                    operator.send(goals.pop(0)[1])
            elif time.monotonic() - last_progress > STALL_SECONDS:
                print(f'blimp demo: simulated time stuck at {last_t:.2f} s for {STALL_SECONDS} wall s',
                      file=sys.stderr)
                return 1
            at_checkpoint = checkpoints and sim.sim.t - t0 >= checkpoints[0]
            if sim.sim.t >= next_print or at_checkpoint:
                with np.errstate(over='ignore', invalid='ignore'):   # diverging physics: the sim reports it
                    # the blimp as it is now (drift)
                    test = held_out_set(sim.sim.model, FLIGHT_TEST_SIZE, seed=FLIGHT_TEST_SEED)
                nominal = nominal_rmse(core.config, *test)
                err = rmse(core.model, *test) if core.fitted else np.full(ns, np.nan)
                n = len(core.active)
                if sim.sim.t >= next_print:
                    next_print += args.progress
                    if not curve or curve[-1][1] != n:
                        curve.append((sim.sim.t, n, *err))
                    scores = 'no model yet'
                    if core.fitted:
                        scores = (f'RMSE h {err[0]:.4f} m ({err[0] / nominal[0]:.2f}x nominal)  '
                                  f'ḣ {err[1]:.4f} m/s ({err[1] / nominal[1]:.2f}x)')
                    print(f't={sim.sim.t:6.1f} s  active set {n:3d}  transitions {len(core.posterior):5d}  '
                          f'{scores}  best gain {gain_text(learner.best_gain)}', file=sys.stderr)
                if at_checkpoint:
                    flight.append((checkpoints.pop(0), *(err / nominal)))
        wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
        print(f'summary: {args.duration:.0f} simulated s in {wall:.1f} wall s '
              f'({args.duration / wall:.1f}x real time, {cpu:.1f} CPU s), config {config_dir}; '
              f'active set {len(learner.learner.active)}; '
              f'targets reached {learner.learner.counts["reached"]}, abandoned '
              f'{learner.learner.counts["abandoned"]}; transitions {learner.pairer.accepted}, '
              f'rejected {dict(learner.pairer.rejected)}; controller fallbacks '
              f'{ {k: v for k, v in ctrl.counts.items() if k.startswith("fallback")} }')
        print('flight: ' + log.summary(core, ctrl.config, ctrl.tracker).line())
        if args.goals:
            now = f'goal, trim {core.trim:.3f}' if learner.mode == 'goal' else learner.mode
            print(f'goals (learning {"on" if learner.config.learning else "off"}; the learner now: {now}): '
                  f'rise time to 90 % of the step, overshoot past the goal, settling within 5 cm, '
                  f'steady-state error over its last 10 s, RMS height error over its span')
            for m in schedule_metrics(times, log.h, args.goals, args.duration):
                print('  ' + m.line())
        print('learning in flight time (RMSE / nominal model\'s, h, ḣ): '
              + '; '.join(f'{t:.0f} s {h:.2f}, {hd:.2f}' if np.isfinite(h) else f'{t:.0f} s no model'
                          for t, h, hd in flight))
        if bag_dir is not None:
            graph.recorder.close_bag()
            print(f'bag: {bag_dir}')
            if len(curve) > 1:
                png = bag_dir.parent / f'{bag_dir.name}_learning_curve.png'
                c = np.array(curve)
                plot_curve(png, c[:, 0], c[:, 1], c[:, 2:], f'blimp demo, rule {learner.config.rule}')
                print(f'learning curve: {png}')
            png = bag_dir.parent / f'{bag_dir.name}_model_map.png'
            pub = learner.last_publication
            rgb, _ = model_map(core, None if pub is None else pub.a_star, None if pub is None else pub.s_star,
                               learner.config.model_map_size)
            print(f'model map: {write_png(png, rgb)}')
        return 0
