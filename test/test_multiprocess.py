"""The four entry points as separate processes over real DDS (LOCALHOST discovery, own domain)."""
import os
import signal
import subprocess
from pathlib import Path

import pytest
from entry_points import executable
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from blimp_learning.bag.reader import read_run
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS

#: Processes over DDS, signals and timing: run after the parallel tests, alone (Makefile `test`).
pytestmark = pytest.mark.solo

ROOT = Path(__file__).resolve().parents[1]


def test_entry_points_run_the_loop_and_exit_cleanly_on_a_signal(localhost_graph, ros_domain, tmp_path):
    """SIGINT stops the sim and the controller, SIGTERM the learner and the recorder."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    cfg = ROOT / 'config'
    bag = tmp_path / 'bag'
    sim_time = ['-p', 'use_sim_time:=true']
    commands = {
        'recorder': ['blimp_recorder_node', '--ros-args', '--params-file', cfg / 'recorder.yaml',
                     '-p', f'output_dir:={bag}', *sim_time],
        'learner': ['blimp_learner_node', '--ros-args', '--params-file', cfg / 'learner.yaml',
                    '-p', f'model_path:={tmp_path / "learner.npz"}', *sim_time],
        'controller': ['blimp_controller_node', '--ros-args', '--params-file', cfg / 'controller.yaml',
                       *sim_time],
        'sim': ['blimp_sim_node', '--ros-args', '--params-file', cfg / 'sim.yaml',
                '-p', 'publish_clock:=true', '-p', 'real_time_factor:=8.0', '-p', 'wait_for_subscribers:=3'],
    }
    graph = localhost_graph
    procs = {}
    try:
        for name, cmd in commands.items():
            procs[name] = subprocess.Popen([executable(cmd[0]), *map(str, cmd[1:])], env=env,
                                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        # Watch the loop (not the state topic: the sim waits for its 3 state subscribers) until it
        # has run ~35 simulated s and the learner has published, however loaded the machine is.
        seen = {'cmd': 0, 'target': 0}
        watch = graph.add(Node('watch', context=graph.context))
        watch.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                                  lambda msg: seen.__setitem__('cmd', seen['cmd'] + 1), STATE_QOS)
        watch.create_subscription(Float64MultiArray, '/blimp/learner/target',
                                  lambda msg: seen.__setitem__('target', seen['target'] + 1), LATCHED_QOS)
        ran = graph.spin_until(lambda: seen['cmd'] >= 140 and seen['target'] >= 1, timeout=120.0)
        for name, sig in (('sim', signal.SIGINT), ('controller', signal.SIGINT),
                          ('learner', signal.SIGTERM), ('recorder', signal.SIGTERM)):
            assert procs[name].poll() is None, f'{name} died: {procs[name].communicate()[0][-2000:]}'
            procs[name].send_signal(sig)
        outputs = {name: p.communicate(timeout=30)[0] for name, p in procs.items()}
        codes = {name: p.returncode for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    assert ran, seen
    assert codes == dict.fromkeys(commands, 0), {n: outputs[n][-1500:] for n in commands}
    assert all('Traceback' not in out for out in outputs.values())
    run = read_run(bag)
    assert len(run.states.t) > 100 and len(run.commands.t) > 100
    assert len(run.targets.t) >= 1 and len(run.jacobians.t) >= 1
    assert run.recovery is None                 # closed properly
    assert (tmp_path / 'learner.npz').is_file()  # the learner saved on shutdown
