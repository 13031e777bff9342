"""Each node from exec to its first message: the start-up a robot pays before the loop runs.

Spawns ``python -m blimp_learning.ros.<x>_node --ros-args --params-file config/<x>.yaml`` and
times, from just before the exec, the first message this process hears on the node's output:

* sim: the first ``/blimp/state`` (config/sim.yaml: wall clock, publish_clock false);
* controller: the first ``/blimp/motor_cmd`` (this process publishes a state every 10 ms);
* learner: the first ``/blimp/learner/target``. Its first cycle is due one ``retrain_period``
  (2.5 s) after start: the node runs with ``use_sim_time`` and this process publishes /clock
  past it every 10 ms, so the figure is the start-up, not the configured wait;
* recorder: it publishes nothing; the time until its bag file exists and until the graph shows
  its subscription to /blimp/state (ready to record).

This process announces itself to DDS every 0.1 s (a Fast DDS profile for it alone; the nodes keep
the defaults): with the default 3 s announcement period a node up in 1 s heard of it up to 3 s
later, a wait of the test rig, not of the node. Peers in the same run: ``python -c pass`` (the
interpreter with the ROS wheels' re-exec) and each node module's import alone. ``--tree DIR``
times the nodes of another checkout too, interleaved with this one's (e.g. a worktree of the
previous main). Target (issue 24): ≤ 1.5 s each.
Run: .venv/bin/python bench/bench_startup.py [--repeats 5] [--tree /tmp/speed-base]
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NODES = ('sim', 'controller', 'learner', 'recorder')
TIMEOUT = 30.0   # wall s to wait for one node's first message
PROFILES = 'FASTRTPS_DEFAULT_PROFILES_FILE'
# Fast DDS participant settings of the probe: announce every 0.1 s, so a new node hears of it at once.
PROBE_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="startup_probe" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


def node_command(node: str, tree: Path, bag_dir: Path) -> list:
    cmd = [sys.executable, '-m', f'blimp_learning.ros.{node}_node',
           '--ros-args', '--params-file', str(tree / 'config' / f'{node}.yaml')]
    if node == 'learner':
        cmd += ['-p', 'use_sim_time:=true']
    if node == 'recorder':
        cmd += ['-p', f'output_dir:={bag_dir}']
    return cmd


def environment(tree: Path, domain: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)   # the child pays the wheels' re-exec as a robot does
    env.pop(PROFILES, None)                          # and runs with Fast DDS's defaults
    return env


class Probe:
    """This process's side: a node that feeds the spawned one and hears its first output."""

    def __init__(self, domain: int, profile: Path):
        os.environ[PROFILES] = str(profile)   # read by the participant rclpy.init creates
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray

        from blimp_learning.ros import msgs
        from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('startup_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.heard = {}
        for topic, kind, qos in (('/blimp/state', Odometry, STATE_QOS),
                                 ('/blimp/motor_cmd', Float64MultiArray, STATE_QOS),
                                 ('/blimp/learner/target', Float64MultiArray, LATCHED_QOS)):
            self.node.create_subscription(kind, topic, lambda msg, topic=topic: self._hear(topic), qos)
        self.state_pub = self.node.create_publisher(Odometry, '/blimp/state', STATE_QOS)
        self.clock_pub = self.node.create_publisher(Clock, '/clock', 10)
        self.state = msgs.state_to_msg(0.0, [0.0, 0.0])
        self.clock = Clock(clock=msgs.sec_to_stamp(3.0))   # past the learner's first cycle (2.5 s)
        self.feed = None

    def _hear(self, topic: str) -> None:
        self.heard.setdefault(topic, time.perf_counter())

    def drain(self, seconds: float = 0.3) -> None:
        """Handle what the previous node sent, so that it is not heard as the next one's."""
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=0.01)
        self.heard.clear()

    def time_node(self, node: str, tree: Path, domain: int) -> dict:
        """Seconds from exec to the node's first output (see the module docstring)."""
        self.drain()
        bag_dir = Path(tempfile.mkdtemp(prefix='bench_startup_')) / 'bag'
        out = {}
        feed = {'controller': lambda: self.state_pub.publish(self.state),
                'learner': lambda: self.clock_pub.publish(self.clock)}.get(node)
        t0 = time.perf_counter()
        proc = subprocess.Popen(node_command(node, tree, bag_dir), env=environment(tree, domain), cwd=tree,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            next_feed = t0
            while time.perf_counter() - t0 < TIMEOUT:
                now = time.perf_counter()
                if feed is not None and now >= next_feed:
                    feed()
                    next_feed = now + 0.01
                self.executor.spin_once(timeout_sec=0.002)
                if node == 'recorder':
                    if 'bag file' not in out and list(bag_dir.glob('*.mcap')):
                        out['bag file'] = time.perf_counter() - t0
                    if 'subscribed' not in out and any(
                            i.node_name == 'blimp_recorder_node'
                            for i in self.node.get_subscriptions_info_by_topic('/blimp/state')):
                        out['subscribed'] = time.perf_counter() - t0
                    if len(out) == 2:
                        break
                else:
                    topic = {'sim': '/blimp/state', 'controller': '/blimp/motor_cmd',
                             'learner': '/blimp/learner/target'}[node]
                    if topic in self.heard:
                        out['first message'] = self.heard[topic] - t0
                        break
                if proc.poll() is not None:
                    raise RuntimeError(f'{node} exited {proc.returncode}: {proc.stderr.read()[-2000:]}')
            else:
                raise RuntimeError(f'{node}: nothing within {TIMEOUT} s')
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            shutil.rmtree(bag_dir.parent, ignore_errors=True)
        return out

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def peer_seconds(code: str, tree: Path) -> float:
    """Wall seconds of ``python -c code`` from exec to exit (the interpreter's own start-up included)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, '-c', code], env=environment(tree, 0), cwd=tree, check=True)
    return time.perf_counter() - t0


def summary(values) -> str:
    v = np.asarray(values)
    return f'{np.median(v):6.2f} s (min {v.min():.2f}, max {v.max():.2f})'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--tree', action='append', default=[],
                        help='another checkout whose nodes are timed too (interleaved)')
    args = parser.parse_args()
    trees = [ROOT, *(Path(t).resolve() for t in args.tree)]
    from domain_coordinator import domain_id
    with domain_id() as did, tempfile.TemporaryDirectory() as tmp:
        domain = int(did)
        profile = Path(tmp) / 'probe_profile.xml'
        profile.write_text(PROBE_PROFILE)
        probe = Probe(domain, profile)
        try:
            results = {}
            for _ in range(args.repeats):
                for node in NODES:
                    for tree in trees:
                        for what, sec in probe.time_node(node, tree, domain).items():
                            results.setdefault((tree, node, what), []).append(sec)
                for tree in trees:
                    results.setdefault((tree, 'python -c pass', 'exit'), []).append(
                        peer_seconds('pass', tree))
                    for node in NODES:
                        results.setdefault((tree, f'import {node}_node', 'exit'), []).append(
                            peer_seconds(f'import blimp_learning.ros.{node}_node', tree))
        finally:
            probe.close()
    print(f'exec to first message, median of {args.repeats} (target ≤ 1.5 s); '
          f'sim, controller, recorder with config/<x>.yaml; learner with use_sim_time')
    for tree in trees:
        print(f'\n{tree}')
        for (t, node, what), values in results.items():
            if t == tree:
                print(f'  {node:22s} {what:14s} {summary(values)}')


if __name__ == '__main__':
    main()
