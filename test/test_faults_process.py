"""The learner process killed mid-run (SIGKILL) and restarted from its saved model.

The sim and the controller run in this process (a SingleThreadedExecutor, sim time from the
sim's /clock, 10x real time); the learner is the ``blimp_learner_node`` entry point in its own
process on the same private domain (LOCALHOST discovery). Neither the sim nor the controller is
restarted: the controller must notice the stale model within ``model_timeout``, publish the
safe command and say WARN on /diagnostics; the restarted learner must resume from the state it
saved (its active set and fitted GP) and the controller must track its targets again.
"""
import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from entry_points import executable
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.parameters import STATE_QOS
from blimp_learning.ros.sim_node import BlimpSimNode, parameter_overrides_from_yaml

#: Processes over DDS, signals and timing: run after the parallel tests, alone (Makefile `test`).
pytestmark = pytest.mark.solo

ROOT = Path(__file__).resolve().parents[1]
LEARNER = executable('blimp_learner_node')
SAFE = 0.07
MODEL_TIMEOUT = 4.0     # sim seconds
#: Wall seconds any one awaited condition may take: generous, since on a loaded machine a
#: learner process takes many times its usual 2-5 s to start and fit (each wait returns as soon
#: as its condition holds). The whole test: under pytest's timeout for it, TIMEOUT.
DEADLINE, TIMEOUT = 120.0, 900


def start_learner(domain, log_path, model_path, *extra):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1')   # small fits; 2 shared cores
    argv = [LEARNER, '--ros-args', '--params-file', str(ROOT / 'config' / 'learner.yaml'),
            '-p', 'use_sim_time:=true', '-p', f'model_path:={model_path}', '-p', 'save_period:=0.3',
            '-p', 'n_candidates:=300', '-p', 'target_timeout:=3.0', '-p', 'restarts:=0']
    for p in extra:
        argv += ['-p', p]
    log = open(log_path, 'w')
    return subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT), log


def saved_rows(path):
    """(active-set rows, has a fitted GP) of a saved learner state, or (0, False)."""
    try:
        with np.load(path) as f:
            return len(f['S']), 'gp' in f.files
    except (OSError, ValueError, KeyError, EOFError):
        return 0, False


class Monitor:
    def __init__(self, graph):
        self.node = graph.add(Node('monitor', context=graph.context))
        self.commands = []          # (sim time, value)
        self.learner, self.controller = [], []
        self.node.create_subscription(Float64MultiArray, '/blimp/motor_cmd', self._on_cmd, STATE_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_cmd(self, msg):
        self.commands.append(msg.data[0])

    def _on_diag(self, msg):
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name == 'blimp_learning/learner':
                self.learner.append(values)
            elif st.name == 'blimp_learning/controller':
                self.controller.append((st.level, st.message, values))


@pytest.mark.timeout(TIMEOUT)
def test_learner_killed_and_restarted_from_its_saved_model(localhost_graph, ros_domain, tmp_path):
    graph = localhost_graph
    sim_params = parameter_overrides_from_yaml(ROOT / 'config' / 'sim.yaml')
    sim_params += [Parameter('publish_clock', value=True), Parameter('real_time_factor', value=10.0)]
    sim_params += [Parameter('wait_for_subscribers', value=2)]   # the controller and the learner
    sim = graph.add(BlimpSimNode(context=graph.context, parameter_overrides=sim_params))
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('model_timeout', value=MODEL_TIMEOUT),
        Parameter('safe_command', value=SAFE), Parameter('diagnostics_period', value=0.1)]))
    mon = Monitor(graph)
    model_path = tmp_path / 'learner.npz'
    procs = []
    try:
        first, log1 = start_learner(ros_domain, tmp_path / 'learner1.log', model_path)
        procs.append(first)
        # Run until the learner has saved a fitted model, with the controller tracking it.
        assert graph.spin_until(lambda: saved_rows(model_path)[1] and ctrl.fallback == '', DEADLINE), \
            (tmp_path / 'learner1.log').read_text()[-2000:]
        n_saved, _ = saved_rows(model_path)
        assert n_saved >= 4
        first.send_signal(signal.SIGKILL)
        first.wait(DEADLINE)
        steps_at_kill = sim.sim.k
        seq_before = ctrl.model_seq
        # The controller notices within model_timeout (sim time) of its last model's stamp and
        # falls back. That model may be one the learner sent just before it died, still queued
        # while nothing spun: the stamp is read at the detection, not at the kill.
        assert graph.spin_until(lambda: ctrl.fallback == 'stale_model', DEADLINE)
        detected_at = sim.sim.t
        assert detected_at - ctrl.model_stamp <= MODEL_TIMEOUT + 2 * sim.sim.model.dt
        assert graph.spin_until(lambda: any(lvl == DiagnosticStatus.WARN and m == 'stale_model'
                                            for lvl, m, _ in mon.controller[-3:]), DEADLINE)
        # From the first safe command the monitor hears on (commands arrive in order: any sent
        # before the fallback come before it), only the safe command, for 20 commands.
        n_cmd = len(mon.commands)
        assert graph.spin_until(lambda: SAFE in mon.commands[n_cmd:], DEADLINE)
        n_cmd += mon.commands[n_cmd:].index(SAFE)
        assert graph.spin_until(lambda: len(mon.commands) >= n_cmd + 20, DEADLINE)
        assert set(mon.commands[n_cmd:]) == {SAFE}
        # Restart the learner alone, from what it saved.
        second, log2 = start_learner(ros_domain, tmp_path / 'learner2.log', model_path,
                                     f'load_path:={model_path}')
        procs.append(second)
        assert graph.spin_until(lambda: ctrl.fallback == '' and ctrl.model_seq is not None
                                and ctrl.model_stamp > detected_at, DEADLINE), \
            (tmp_path / 'learner2.log').read_text()[-2000:]
        assert graph.spin_until(lambda: mon.learner
                                and int(mon.learner[-1]['active_set_size']) >= n_saved, DEADLINE)
        n_cmd = len(mon.commands)
        # LQR again, not the safe command.
        assert graph.spin_until(lambda: any(a != SAFE for a in mon.commands[n_cmd:]), DEADLINE)
        assert ctrl.model_seq != seq_before or ctrl.model_stamp > detected_at
        assert sim.sim.k > steps_at_kill                              # the sim never stopped
        # SIGTERM, not SIGINT: Python raises KeyboardInterrupt wherever SIGINT lands, and landing
        # inside rclpy's Future.__init__ prints an "Exception ignored in Future.__del__" traceback
        # (seen here once; the exit is still clean). That noise is rclpy's, not this test's subject.
        second.send_signal(signal.SIGTERM)
        assert second.wait(DEADLINE) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
        for log in (locals().get('log1'), locals().get('log2')):
            if log is not None:
                log.close()
    out = (tmp_path / 'learner2.log').read_text()
    resumed = re.search(rf'resumed from {re.escape(str(model_path))}: (\d+) points', out)
    assert resumed and int(resumed.group(1)) >= n_saved, out[-2000:]
    assert 'Traceback' not in out
    assert np.all(np.abs(mon.commands) <= 1.0) and np.all(np.isfinite(mon.commands))
