"""blimp_sim_node in rclpy executors (no launch): fast sim time, lockstep reproducibility,
parameter validation, command rejection, zero-order hold and the stale fallback."""
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, MultiArrayLayout

from blimp_learning.ros import msgs
from blimp_learning.ros.sim_node import (
    COMMAND_TOPIC,
    STATE_QOS,
    STATE_TOPIC,
    BlimpSimNode,
    SimConfigError,
    parameter_overrides_from_yaml,
)

ROOT = Path(__file__).resolve().parents[1]


def _params(**kw):
    return [Parameter(k, value=v) for k, v in kw.items()]


class Commander(Node):
    """Test controller: answers every state with a deterministic command; optional sim-time timer."""

    def __init__(self, context, timer_period=None, name='commander'):
        super().__init__(name, context=context, parameter_overrides=_params(use_sim_time=True))
        self.states, self.commands, self.ticks = [], [], 0
        self.pub = self.create_publisher(Float64MultiArray, COMMAND_TOPIC, STATE_QOS)
        self.create_subscription(Odometry, STATE_TOPIC, self._on_state, STATE_QOS)
        if timer_period is not None:
            self.create_timer(timer_period, self._tick)

    def law(self, t, s):
        return float(np.clip(-2.0 * s[0] - 3.0 * s[1] + 0.8 * math.sin(0.7 * t), -1.0, 1.0))

    def _on_state(self, msg):
        t, s = msgs.state_from_msg(msg)
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.states.append((ns, s[0], s[1]))
        a = self.law(t, s)
        self.commands.append(a)
        self.pub.publish(msgs.command_to_msg([a]))

    def _tick(self):
        self.ticks += 1


def _spin(executor, pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not pred():
        executor.spin_once(timeout_sec=0.01)
    return pred()


def test_sixty_sim_seconds_with_clock_run_faster_than_real_time(graph):
    commander = graph.add(Commander(graph.context, timer_period=0.1))
    sim = graph.add(BlimpSimNode(context=graph.context, parameter_overrides=_params(
        publish_clock=True, real_time_factor=math.inf, wait_for_subscribers=1)))
    t0 = time.monotonic()
    assert graph.spin_until(lambda: commander.states and commander.states[-1][0] >= 60e9, timeout=50.0)
    graph.spin_until(lambda: commander.get_clock().now().nanoseconds >= 60e9, timeout=5.0)
    wall = time.monotonic() - t0
    print(f'\nsim node + commander: {sim.sim.t:.2f} sim s in {wall:.2f} wall s '
          f'= {sim.sim.t / wall:.1f} sim-s per wall-s')
    assert commander.get_clock().now().nanoseconds >= 60e9    # the commander's sim clock got there
    assert len(commander.states) >= 0.9 * 241                 # 4 Hz over 60 s, a few may drop
    assert commander.ticks > 50                               # sim-time timers fire from /clock
    assert sim.stats['commands_accepted'] > 100
    stamps = np.array([s[0] for s in commander.states])
    assert np.all(np.diff(stamps) > 0) and np.all(np.diff(stamps) % 250_000_000 == 0)


def _lockstep_run(context, seed, n_states=160):
    executor = SingleThreadedExecutor(context=context)
    commander = Commander(context)
    sim = BlimpSimNode(context=context, parameter_overrides=_params(
        publish_clock=True, real_time_factor=0.0, lockstep=True, seed=seed, wait_for_subscribers=1,
        L0_walk=0.01, lockstep_timeout=5.0))
    for n in (commander, sim):
        executor.add_node(n)
    try:
        assert _spin(executor, lambda: len(commander.states) >= n_states, timeout=20.0)
        return list(commander.states[:n_states]), list(commander.commands[:n_states]), sim.stats
    finally:
        executor.shutdown()
        sim.destroy_node()
        commander.destroy_node()


def test_lockstep_runs_are_bit_identical_for_one_seed(ros_context):
    a_states, a_cmds, a_stats = _lockstep_run(ros_context, seed=7)
    b_states, b_cmds, b_stats = _lockstep_run(ros_context, seed=7)
    c_states, _, _ = _lockstep_run(ros_context, seed=8)
    assert a_states == b_states and a_cmds == b_cmds         # exact float equality, every step
    assert a_states != c_states
    assert a_stats['lockstep_timeouts'] == 0 and a_stats['stale_steps'] == 0
    assert a_states[0][0] == 0 and a_states[-1][0] == (len(a_states) - 1) * 250_000_000


def test_lockstep_steps_after_timeout_without_a_controller(graph):
    sim = graph.add(BlimpSimNode(context=graph.context, parameter_overrides=_params(
        lockstep=True, real_time_factor=0.0, lockstep_timeout=0.02, warn_period=100.0)))
    assert graph.spin_until(lambda: sim.stats['steps'] >= 3, timeout=5.0)
    assert sim.stats['lockstep_timeouts'] >= 3 and sim.stats['stale_steps'] >= 3
    assert sim.sim.last_action.tolist() == [0.0]


def _command(data, offset=0):
    msg = Float64MultiArray()
    msg.layout = MultiArrayLayout(data_offset=offset)
    msg.data = list(data)
    return msg


def test_bad_commands_are_counted_and_the_held_command_kept(graph):
    sim = graph.add(BlimpSimNode(context=graph.context, start_timer=False, parameter_overrides=_params(
        command_timeout=0.5, safe_action=[-0.1])))
    tester = graph.add(Node('tester', context=graph.context))
    pub = tester.create_publisher(Float64MultiArray, COMMAND_TOPIC, STATE_QOS)
    assert graph.spin_until(lambda: pub.get_subscription_count() > 0)

    sim.step_once()                                   # no command yet: safe action
    assert sim.sim.last_action.tolist() == [-0.1] and sim.stats['stale_steps'] == 1
    pub.publish(msgs.command_to_msg([0.5]))
    assert graph.spin_until(lambda: sim.stats['commands_accepted'] == 1)
    for bad in (_command([0.1, 0.2]), _command([math.nan]), _command([math.inf]), _command([]),
                _command([0.3], offset=5)):
        pub.publish(bad)
    assert graph.spin_until(lambda: sim.stats['commands_rejected'] == 5)
    ages = []
    for _ in range(4):                                # ages 0, 0.25, 0.5, 0.75 s against 0.5 s
        sim.step_once()
        ages.append(sim.sim.last_action[0])
    assert ages == [0.5, 0.5, 0.5, -0.1]
    assert sim.stats['stale_steps'] == 2

    pub.publish(msgs.command_to_msg([3.0]))           # saturated, not rejected
    assert graph.spin_until(lambda: sim.stats['commands_accepted'] == 2)
    sim.step_once()
    assert sim.sim.last_action.tolist() == [1.0] and sim.stats['commands_rejected'] == 5


@pytest.mark.parametrize('override, name', [
    ({'dt': -1.0}, 'dt'), ({'safe_action': [2.0]}, 'safe_action'), ({'seed': 'x'}, 'seed'),
    ({'preset': 'moon'}, 'preset'), ({'real_time_factor': -2.0}, 'real_time_factor'),
    ({'initial_state': [0.0]}, 'initial_state'), ({'c2': -0.5}, 'c2'),
    ({'process_noise_std': [0.1, -0.1]}, 'process_noise_std'), ({'lockstep': 1}, 'lockstep')])
def test_bad_start_up_parameters_name_the_parameter(ros_context, override, name):
    with pytest.raises(SimConfigError, match=name):
        BlimpSimNode(context=ros_context, start_timer=False, parameter_overrides=_params(**override))


def test_run_time_parameter_changes_are_validated(graph):
    sim = graph.add(BlimpSimNode(context=graph.context, start_timer=False))
    bad = sim.set_parameters(_params(c2=-1.0))[0]
    assert not bad.successful and "'c2'" in bad.reason
    assert not sim.set_parameters(_params(real_time_factor=-1.0))[0].successful
    assert not sim.set_parameters(_params(seed=3))[0].successful       # read-only
    assert sim.get_parameter('c2').value == 0.51 and sim.sim.model.c2 == 0.51
    assert sim.set_parameters(_params(k_T=0.35, tau_m=0.2))[0].successful is True
    assert sim.sim.model.k_T == 0.35 and sim.sim.state.shape == (3,)   # motor lag state added
    sim.step_once([1.0])
    assert np.all(np.isfinite(sim.sim.observed))


def test_config_files_load_and_validate(ros_context):
    real = BlimpSimNode(context=ros_context, start_timer=False,
                        parameter_overrides=parameter_overrides_from_yaml(ROOT / 'config/sim.yaml'))
    paper = BlimpSimNode('blimp_sim_paper', context=ros_context, start_timer=False,
                         parameter_overrides=parameter_overrides_from_yaml(ROOT / 'config/paper/sim.yaml'))
    try:
        assert real.sim.model.dt == 0.25 and real.sim.model.m_eff == pytest.approx(1.905)
        assert paper.sim.model.dt == 0.2 and paper.sim.model.k_T == 10.0
        assert paper.config.lockstep and math.isinf(paper.config.real_time_factor)
    finally:
        real.destroy_node()
        paper.destroy_node()


def test_entry_point_exits_non_zero_without_traceback_on_a_bad_parameter():
    proc = subprocess.run([sys.executable, '-m', 'blimp_learning.ros.sim_node',
                           '--ros-args', '-p', 'dt:=-1.0'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'parameter dt: ' in proc.stderr and 'Traceback' not in proc.stderr


def test_a_state_gone_non_finite_is_an_error_not_a_stall(graph):
    sim = graph.add(BlimpSimNode(context=graph.context, start_timer=False,
                                 parameter_overrides=_params(k_T=1e6)))
    statuses = []
    probe = graph.add(Node('probe', context=graph.context))
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), 10)
    first = sim.step_once([0.0]).copy()
    held = sim.step_once([1.0])                    # full thrust of 1e6 N: RK4 overflows
    assert sim.failed and 'k_T' in sim.failure and 'non-finite' in sim.failure
    np.testing.assert_array_equal(held, first)     # the last finite state, time not advanced
    assert sim.sim.k == 1 and np.all(np.isfinite(sim.sim.state))
    np.testing.assert_array_equal(sim.step_once([0.0]), first)   # no more steps
    assert graph.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for s in statuses), 5.0)
    error = next(s for s in statuses if s.level == DiagnosticStatus.ERROR)
    assert error.name == 'blimp_sim/physics' and 'k_T' in error.message


def test_the_entry_point_exits_1_when_the_state_goes_non_finite(ros_domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    proc = subprocess.run([str(Path(sys.executable).parent / 'blimp_sim_node'), '--ros-args',
                           '-p', 'k_T:=1000000.0', '-p', 'safe_action:=[1.0]',
                           '-p', 'real_time_factor:=0.0'],
                          env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr
    assert 'non-finite' in proc.stderr and 'k_T' in proc.stderr
