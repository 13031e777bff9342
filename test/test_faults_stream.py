"""Faults in the state stream and the clock, with the real learner and controller nodes over DDS.

* A driver stall (no state for longer than ``state_timeout``; the hardware's stamps jump by
  the gap): the controller publishes the safe command once and reports WARN, the learner pairs
  no transition across the gap, and both carry on when the states come back.
* /clock jumps backwards (a sim reset) and forwards (a pause) under ``use_sim_time``: pairing
  resets, no transition spans a jump, the learner's sim-time timer keeps firing and the
  controller keeps answering every state.

State values carry their index (h = −0.9 + 0.01·i), so a transition's ends tell which two
states it joined.
"""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64MultiArray

from blimp_learning.ros import msgs
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS
from blimp_learning.ros.sim_node import BlimpSimNode

#: Processes over DDS, signals and timing: run after the parallel tests, alone (Makefile `test`).
pytestmark = pytest.mark.solo

DT = 0.25
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.0], [0.04]])


def h_of(i):
    return -0.9 + 0.01 * i


def index_of(h):
    return int(round((h + 0.9) / 0.01))


# The driver also stands in for the learner's target and Jacobians beside the real learner:
# two publishers there, so the controller's one-learner check is off in these tests.
NO_SOURCE_CHECK = Parameter('source_check_period', value=0.0)


class Driver:
    """The hardware driver's stand-in: states (and /clock), hears commands and diagnostics."""

    def __init__(self, graph):
        self.graph = graph
        self.node = graph.add(Node('driver', context=graph.context))
        self.state = self.node.create_publisher(Odometry, '/blimp/state', STATE_QOS)
        self.clock = self.node.create_publisher(ClockMsg, '/clock', 10)
        self.target = self.node.create_publisher(Float64MultiArray, '/blimp/learner/target', LATCHED_QOS)
        self.jac = self.node.create_publisher(Float64MultiArray, '/blimp/learner/jacobians', LATCHED_QOS)
        self.commands, self.controller_diag = [], []
        self.node.create_subscription(Float64MultiArray, '/blimp/motor_cmd',
                                      lambda m: self.commands.append(m.data[0]), STATE_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg):
        self.controller_diag += [st for st in msg.status if st.name == 'blimp_learning/controller']

    def publish_state(self, t, i, learner):
        """State i at time t; wait until the learner has it, and the controller's answer is heard."""
        n_state, n_cmd, n_mine = learner.received['state'], learner.received['command'], len(self.commands)
        self.state.publish(msgs.state_to_msg(t, [h_of(i), 0.0]))
        assert self.graph.spin_until(lambda: learner.received['state'] > n_state
                                     and learner.received['command'] > n_cmd
                                     and len(self.commands) > n_mine, 10)

    def set_clock(self, t, *nodes):
        msg = ClockMsg()
        msg.clock = msgs.sec_to_stamp(t)
        self.clock.publish(msg)
        ns = msgs.sec_to_stamp(t)
        target = ns.sec * 10**9 + ns.nanosec
        assert self.graph.spin_until(
            lambda: all(n.get_clock().now().nanoseconds == target for n in nodes), 10)


def transitions(learner):
    return list(learner.learner.buffer) + list(learner.pending)


def assert_no_transition_spans(learner, last_before_gap):
    trs = transitions(learner)
    assert trs
    for tr in trs:
        i, j = index_of(tr.s[0]), index_of(tr.s_next[0])
        assert j == i + 1, (i, j)
        assert i not in last_before_gap, f'transition from state {i} spans a gap'


def test_driver_stall_gives_the_safe_command_and_no_transition_across_the_gap(graph):
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('inline_cycle', value=True), Parameter('retrain_period', value=1000.0)]))
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[NO_SOURCE_CHECK,
        Parameter('state_timeout', value=0.8), Parameter('safe_command', value=0.05),
        Parameter('diagnostics_period', value=0.1), Parameter('model_timeout', value=1e12)]))
    drv = Driver(graph)
    assert graph.spin_until(lambda: drv.state.get_subscription_count() >= 2
                            and drv.jac.get_subscription_count() >= 1, 10)
    drv.target.publish(msgs.target_to_msg(1.0, 1, [0.0, 0.0], [0.0]))
    drv.jac.publish(msgs.jacobians_to_msg(1.0, 1, DT, A, B, np.zeros(2)))
    assert graph.spin_until(lambda: ctrl.model_seq == 1, 10)
    t0 = 1000.0
    for i in range(10):                       # hardware stamps, one period apart
        drv.publish_state(t0 + DT * i, i, learner)
    assert ctrl.counts['state_stalls'] == 0 and all(a != 0.05 for a in drv.commands)
    n_cmd = len(drv.commands)
    # The stall: no state for > state_timeout (wall); the driver's own clock runs on (5 s).
    assert graph.spin_until(lambda: ctrl.counts['state_stalls'] == 1 and len(drv.commands) > n_cmd, 5)
    assert drv.commands[n_cmd:] == [0.05]     # one safe command, not a stream of them
    assert graph.spin_until(lambda: any(d.level == DiagnosticStatus.WARN and d.message == 'state_stalled'
                                        for d in drv.controller_diag), 5)
    graph.spin_until(lambda: False, 0.3)
    assert len(drv.commands) == n_cmd + 1
    for i in range(10, 20):
        drv.publish_state(t0 + 5.0 + DT * i, i, learner)
    assert not ctrl._stalled and all(a != 0.05 for a in drv.commands[n_cmd + 1:])
    assert len(drv.commands) == n_cmd + 1 + 10
    n_diag = len(drv.controller_diag)
    assert graph.spin_until(lambda: len(drv.controller_diag) > n_diag
                            and drv.controller_diag[-1].level == DiagnosticStatus.OK, 5)
    assert learner.pairer.rejected['period'] == 1
    assert learner.pairer.accepted == 18      # 9 before the gap, 9 after, none across it
    assert_no_transition_spans(learner, {9})


def test_a_stalled_sim_freezes_its_time_and_applies_the_safe_command_it_was_sent(graph):
    # The sim's time stops with it, so there is no gap to reject: the one transition after the
    # stall must pair the safe command, which is what the sim applied.
    sim = graph.add(BlimpSimNode(context=graph.context, start_timer=False))
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('inline_cycle', value=True), Parameter('retrain_period', value=1000.0)]))
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[NO_SOURCE_CHECK,
        Parameter('state_timeout', value=0.5), Parameter('safe_command', value=0.05),
        Parameter('model_timeout', value=1e12)]))
    drv = Driver(graph)
    assert graph.spin_until(lambda: sim.state_pub.get_subscription_count() >= 2
                            and ctrl.cmd_pub.get_subscription_count() >= 3, 10)
    drv.target.publish(msgs.target_to_msg(1.0, 1, [0.5, 0.0], [0.0]))
    drv.jac.publish(msgs.jacobians_to_msg(1.0, 1, DT, A, B, A @ [0.5, 0.0]))
    assert graph.spin_until(lambda: ctrl.model_seq == 1, 10)

    def step(extra=0):
        sim.step_once()             # the first call publishes the initial state too
        n = sim.sim.k + 1 + extra   # states published (+ the safe command): commands to hear
        assert graph.spin_until(lambda: learner.received['command'] == n
                                and sim.stats['commands_accepted'] == n, 10)
    for _ in range(8):
        step()
    assert ctrl.counts['state_stalls'] == 0
    n = sim.stats['commands_accepted']
    assert graph.spin_until(lambda: ctrl.counts['state_stalls'] == 1
                            and sim.stats['commands_accepted'] == n + 1, 5)   # the safe command
    step(extra=1)
    assert sim.sim.last_action.tolist() == [0.05]
    trs = list(learner.pending)
    assert len(trs) == learner.pairer.accepted == 8 and learner.pairer.rejected['period'] == 0
    assert trs[-1].a.tolist() == [0.05] and all(tr.a[0] != 0.05 for tr in trs[:-1])


def test_clock_jumps_reset_pairing_and_timers_keep_firing(graph):
    sim_time = Parameter('use_sim_time', value=True)
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        sim_time, Parameter('inline_cycle', value=True), Parameter('retrain_period', value=1.0),
        Parameter('n_candidates', value=100)]))
    ctrl = graph.add(ControllerNode(context=graph.context, parameter_overrides=[NO_SOURCE_CHECK, sim_time]))
    drv = Driver(graph)
    assert graph.spin_until(lambda: drv.state.get_subscription_count() >= 2
                            and drv.clock.get_subscription_count() >= 2, 10)
    segments = [np.arange(1.0, 10.01, DT), np.arange(30.0, 34.01, DT), np.arange(3.0, 7.01, DT)]
    i, last_before_jump, cycles, fallbacks = 0, set(), [], []
    for times in segments:
        for t in times:
            drv.set_clock(t, learner, ctrl)
            drv.publish_state(t, i, learner)
            fallbacks.append((t, ctrl.fallback))
            i += 1
        last_before_jump.add(i - 1)
        cycles.append(learner.cycles)
    n_states = i
    # Pairing reset at each jump, and no transition spans one.
    assert learner.pairer.rejected['time_backwards'] == 1
    assert learner.pairer.rejected['period'] == 1
    assert learner.pairer.accepted == n_states - 3
    assert_no_transition_spans(learner, last_before_jump - {n_states - 1})
    # The sim-time retrain timer fired in every segment, after each jump too.
    assert 0 < cycles[0] < cycles[1] < cycles[2], cycles
    assert learner.last_publication is not None
    # The pause timed the target out (a new one from t=30); after the reset to t=3 the target
    # is timed from the reset, not from its future start. The controller answered every state
    # and kept tracking the learner's model after the reset.
    assert learner.learner.counts['abandoned'] >= 1
    assert learner.learner.counts['clock_backwards'] == 1
    assert learner.learner.target_since <= 7.0
    assert ctrl.counts['commands'] == n_states
    after_reset = fallbacks[len(segments[0]) + len(segments[1]) + 2:]
    assert after_reset and all(f == '' for _, f in after_reset), after_reset
