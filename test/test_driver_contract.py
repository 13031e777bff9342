"""Conformance of a state publisher to the hardware-driver contract (docs/driver_contract.md).

In the suite these checks run against blimp_sim_node in-process, and once against the node
as a separate process. To check a real driver, start it, then run this module alone:

    BLIMP_CONTRACT_EXTERNAL=1 ROS_DOMAIN_ID=<its domain> \\
        .venv/bin/python -m pytest test/test_driver_contract.py -q -s

Environment: BLIMP_CONTRACT_EXTERNAL (1: do not start the sim), BLIMP_CONTRACT_STATE_TOPIC
(/blimp/state), BLIMP_CONTRACT_CMD_TOPIC (/blimp/motor_cmd), BLIMP_CONTRACT_RATE_HZ (4.0),
BLIMP_CONTRACT_RATE_TOL (0.1, fraction), BLIMP_CONTRACT_AMPLITUDE (0.5, the |a| of the
motor test), BLIMP_CONTRACT_PULSE_S (2.0 s per pulse), BLIMP_CONTRACT_DISCOVERY_RANGE
(SUBNET; LOCALHOST for a driver on this machine), BLIMP_CONTRACT_WAIT_S (30, wall seconds
to wait for each check). The motor test drives the vehicle up then down for one pulse each:
fly it where that is safe.
"""
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

#: Processes over DDS, signals and timing: run after the parallel tests, alone (Makefile `test`).
pytestmark = pytest.mark.solo

EXTERNAL = os.environ.get('BLIMP_CONTRACT_EXTERNAL', '') == '1'
if EXTERNAL:   # conftest confines discovery to this process; a driver lives elsewhere
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get('BLIMP_CONTRACT_DISCOVERY_RANGE', 'SUBNET')

STATE_TOPIC = os.environ.get('BLIMP_CONTRACT_STATE_TOPIC', '/blimp/state')
CMD_TOPIC = os.environ.get('BLIMP_CONTRACT_CMD_TOPIC', '/blimp/motor_cmd')
RATE_HZ = float(os.environ.get('BLIMP_CONTRACT_RATE_HZ', '4.0'))
RATE_TOL = float(os.environ.get('BLIMP_CONTRACT_RATE_TOL', '0.1'))
AMPLITUDE = float(os.environ.get('BLIMP_CONTRACT_AMPLITUDE', '0.5'))
PULSE_S = float(os.environ.get('BLIMP_CONTRACT_PULSE_S', '2.0'))
WAIT_S = float(os.environ.get('BLIMP_CONTRACT_WAIT_S', '30'))
SIM_RTF = 8.0   # the in-suite sim runs 8x real time


class Probe:
    """A node that records the state stream and can command the motor like a controller."""

    def __init__(self, context):
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.node = Node('contract_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.received = []          # (msg, wall receive time)
        self.command = None         # republished on every state, like a controller
        self.send_bad = False
        self.pub = self.node.create_publisher(Float64MultiArray, CMD_TOPIC, qos)
        self.node.create_subscription(Odometry, STATE_TOPIC, self._on_state, qos)

    def _on_state(self, msg):
        from blimp_learning.ros import msgs
        self.received.append((msg, time.monotonic()))
        if self.command is not None:
            if self.send_bad:   # the driver must drop these and keep the last good command
                self.pub.publish(msgs.command_to_msg([self.command, self.command]))
                self.pub.publish(msgs.command_to_msg([math.nan]))
            self.pub.publish(msgs.command_to_msg([self.command]))

    def spin_until(self, pred, timeout=WAIT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not pred():
            self.executor.spin_once(timeout_sec=0.01)
        return pred()

    def collect(self, n):
        start = len(self.received)
        assert self.spin_until(lambda: len(self.received) >= start + n), \
            f'only {len(self.received) - start} of {n} state messages on {STATE_TOPIC}'
        return self.received[start:start + n]

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


def _sim_node(context, **params):
    from rclpy.parameter import Parameter

    from blimp_learning.ros.sim_node import BlimpSimNode
    params = {'real_time_factor': SIM_RTF, **params}
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return BlimpSimNode(context=context, parameter_overrides=overrides)


@pytest.fixture
def probe(request):
    """A Probe on the driver's domain (external) or next to an in-process sim (suite)."""
    if EXTERNAL:
        import rclpy
        from rclpy.context import Context
        context = Context()
        rclpy.init(context=context, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
        p = Probe(context)
        yield p
        p.close()
        context.try_shutdown()
        return
    context = request.getfixturevalue('ros_context')
    p = Probe(context)
    sim = _sim_node(context)
    p.executor.add_node(sim)
    yield p
    p.close()
    sim.destroy_node()


# --- the checks (shared by the in-process and the multi-process runs) -----------------------

def check_graph(p):
    """Type and QoS of the state publisher; a command subscriber of the right type."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    found = p.spin_until(lambda: p.node.get_publishers_info_by_topic(STATE_TOPIC)
                         and p.node.get_subscriptions_info_by_topic(CMD_TOPIC))
    assert found, f'no publisher of {STATE_TOPIC} or no subscriber of {CMD_TOPIC} on the graph'
    pubs = p.node.get_publishers_info_by_topic(STATE_TOPIC)
    assert {i.topic_type for i in pubs} == {'nav_msgs/msg/Odometry'}
    for info in pubs:
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert info.qos_profile.durability == DurabilityPolicy.VOLATILE
    subs = p.node.get_subscriptions_info_by_topic(CMD_TOPIC)
    assert {i.topic_type for i in subs} == {'std_msgs/msg/Float64MultiArray'}


def check_messages(p, wall_scale):
    """Frames, finite values, unit quaternion, covariances, increasing stamps, rate."""
    rows = p.collect(int(4 * RATE_HZ) + 1)
    stamps, walls = [], []
    for msg, wall in rows:
        assert msg.header.frame_id == 'map' and msg.child_frame_id == 'base_link'
        pos, q = msg.pose.pose.position, msg.pose.pose.orientation
        values = [pos.x, pos.y, pos.z, q.x, q.y, q.z, q.w, msg.twist.twist.linear.z,
                  *msg.pose.covariance, *msg.twist.covariance]
        assert all(math.isfinite(v) for v in values), 'non-finite value in the state'
        assert abs(math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2) - 1.0) < 1e-6
        assert msg.pose.covariance[14] >= 0 and msg.twist.covariance[14] >= 0
        stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        walls.append(wall)
    d = np.diff(stamps)
    assert np.all(d > 0), 'stamps must increase strictly'
    period = 1.0 / RATE_HZ
    assert abs(np.median(d) - period) <= RATE_TOL * period, f'median stamp interval {np.median(d):.4f} s'
    assert d.max() <= 3 * period, f'gap of {d.max():.3f} s in the stamps'
    wall_rate = (len(walls) - 1) / (walls[-1] - walls[0])
    print(f'\nstate stream: {1 / np.median(d):.2f} Hz by stamps, {wall_rate:.2f} Hz by wall clock '
          f'(expected {RATE_HZ * wall_scale:.2f})')
    if EXTERNAL:   # hardware runs in real time; the in-suite sim's wall rate is machine-dependent
        assert abs(wall_rate - RATE_HZ) <= 2 * RATE_TOL * RATE_HZ


def _slope(rows):
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m, _ in rows])
    v = np.array([m.twist.twist.linear.z for m, _ in rows])
    return np.polyfit(t - t[0], v, 1)[0]


def check_motor_reaction(p):
    """+a then −a for one pulse each (bad commands interleaved): ḣ rises faster under +a."""
    n = max(4, int(round(PULSE_S * RATE_HZ)))
    p.collect(1)
    p.send_bad = True
    slopes = {}
    try:
        for a in (AMPLITUDE, -AMPLITUDE):
            p.command = a
            p.collect(2)                  # let the command take effect (and any motor lag settle in)
            slopes[a] = _slope(p.collect(n))
    finally:
        p.send_bad = False
        p.command = 0.0
        p.collect(2)
        p.command = None
    print(f'\nḣ slope: {slopes[AMPLITUDE]:+.4f} m/s² at a=+{AMPLITUDE}, '
          f'{slopes[-AMPLITUDE]:+.4f} m/s² at a=-{AMPLITUDE}')
    assert slopes[AMPLITUDE] > slopes[-AMPLITUDE]
    return slopes


# --- tests ---------------------------------------------------------------------------------

def test_state_publisher_is_on_the_graph_with_the_contract_qos(probe):
    check_graph(probe)


def test_state_messages_follow_the_contract(probe):
    check_messages(probe, 1.0 if EXTERNAL else SIM_RTF)


def test_positive_command_makes_hdot_rise_relative_to_negative(probe):
    slopes = check_motor_reaction(probe)
    if not EXTERNAL:    # the sim with the realistic preset, from near hover
        assert slopes[AMPLITUDE] > 0 > slopes[-AMPLITUDE]


@pytest.mark.skipif(EXTERNAL, reason='checks the external path itself against the sim')
def test_contract_holds_for_the_sim_as_a_separate_process(ros_domain, monkeypatch):
    """The external path end to end: blimp_sim_node's entry point in its own process."""
    import rclpy
    from rclpy.context import Context
    env = {**os.environ, 'ROS_DOMAIN_ID': str(ros_domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    # Held until the probe listens: at 8x real time the lift alone would have put the blimp on the
    # ceiling during discovery, where no command moves it up.
    proc = subprocess.Popen([sys.executable, '-m', 'blimp_learning.ros.sim_node', '--ros-args',
                             '-p', f'real_time_factor:={SIM_RTF}', '-p', 'wait_for_subscribers:=1'],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')   # read by rclpy.init below
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    p = Probe(context)
    try:
        check_graph(p)
        check_messages(p, SIM_RTF)
        check_motor_reaction(p)
    finally:
        p.close()
        context.try_shutdown()
        proc.terminate()
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert 'Traceback' not in err, err
