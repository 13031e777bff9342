"""Replay: a recorded run published in lockstep reaches a use_sim_time node unchanged."""
import os
import subprocess
import sys
import time

import pytest
from test_recorder import DT_NS, TARGET_MSG, record_run

from blimp_learning.bag.reader import BagError, open_bag
from blimp_learning.contract import CLOCK, COMMAND, CONTACT, DIAGNOSTICS, JACOBIANS, STATE, TARGET

#: Processes over DDS, signals and timing: run after the parallel tests, alone (Makefile `test`).
pytestmark = pytest.mark.solo

TOPICS = (STATE, COMMAND, TARGET, JACOBIANS, CONTACT, DIAGNOSTICS)


def listener(graph, name, topics=TOPICS):
    """A use_sim_time node logging (topic, bytes, its clock) for every message, raw."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from blimp_learning.contract import CONTRACT
    from blimp_learning.ros.parameters import rclpy_qos
    from blimp_learning.ros.recorder_node import message_class
    node = graph.add(Node(name, context=graph.context,
                          parameter_overrides=[Parameter('use_sim_time', value=True)]))
    got = []
    for topic in topics:
        spec = CONTRACT[topic]
        node.create_subscription(
            message_class(spec.msgtype), topic,
            lambda data, t=topic: got.append((t, bytes(data), node.get_clock().now().nanoseconds)),
            rclpy_qos(spec.qos, depth_min=10), raw=True)
    return node, got


@pytest.fixture
def recorded(graph, tmp_path):
    record_run(graph, tmp_path / 'run', n_states=100)
    return open_bag(tmp_path / 'run')


def test_replay_delivers_the_recorded_sequence_with_its_clock(graph, recorded):
    from rclpy.node import Node

    from blimp_learning.ros.replay import BagPlayer, spin_until_idle
    _, got = listener(graph, 'offline_learner')
    player = BagPlayer(graph.add(Node('player', context=graph.context)), recorded,
                       spin=lambda: spin_until_idle(graph.executor))
    assert player.wait_for_subscribers(10.0, TOPICS) == []
    assert CLOCK not in player.publishers
    n = player.play()
    expected = [(m.topic, m.data, m.timestamp) for m in recorded.messages(TOPICS)]
    # 4 contacts; the player also sends the model map
    assert n == len(expected) + 1 == 100 * 2 + 5 + 2 + 4 + 1
    assert got == expected   # same messages, same order, and now() equals each bag timestamp
    assert player.last_time_ns == 100 * DT_NS

    # Re-published transient_local: a node joining after the replay still gets the target.
    _, late = listener(graph, 'late_controller', (TARGET,))
    assert graph.spin_until(lambda: late, 10.0)
    assert late[0][1] == bytes(recorded.raw(TARGET)[1][0])
    from rclpy.serialization import serialize_message
    assert len(late[0][1]) == len(serialize_message(TARGET_MSG))


def test_replay_of_chosen_topics_and_rejections(graph, recorded):
    from rclpy.node import Node

    from blimp_learning.ros.replay import BagPlayer, spin_until_idle
    _, got = listener(graph, 'states_only', (STATE, COMMAND))
    node = graph.add(Node('player', context=graph.context))
    player = BagPlayer(node, recorded, topics=[STATE], spin=lambda: spin_until_idle(graph.executor))
    assert player.wait_for_subscribers(10.0) == []
    player.play()
    assert [t for t, _, _ in got] == [STATE] * 100
    assert [c for _, _, c in got] == [(k + 1) * DT_NS for k in range(100)]
    with pytest.raises(BagError, match='no topic /nope'):
        BagPlayer(node, recorded, topics=['/nope'])
    with pytest.raises(BagError, match='clock=False'):
        BagPlayer(node, recorded, topics=[CLOCK])
    with pytest.raises(ValueError, match='rate'):
        BagPlayer(node, recorded, rate=0.0)


def test_paced_replay_follows_the_bag_clock(graph, recorded):
    from rclpy.node import Node

    from blimp_learning.ros.replay import BagPlayer, spin_until_idle
    _, got = listener(graph, 'paced', (STATE,))
    player = BagPlayer(graph.add(Node('player', context=graph.context)), recorded, topics=[STATE],
                       rate=200.0, spin=lambda: spin_until_idle(graph.executor))
    player.wait_for_subscribers(10.0)
    player.play()  # 25 s of bag time at 200x: paced, yet every message arrives in order
    assert [c for _, _, c in got] == [(k + 1) * DT_NS for k in range(100)]


def test_cli_replay_reaches_another_process(tmp_path, ros_domain, graph):
    """`blimp replay` in a subprocess, received here over LOCALHOST discovery."""
    record_run(graph, tmp_path / 'run', n_states=30)
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = Context()
    try:
        rclpy.init(context=context, domain_id=ros_domain)
    finally:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    executor = SingleThreadedExecutor(context=context)
    node = Node('remote_listener', context=context,
                parameter_overrides=[Parameter('use_sim_time', value=True)])
    executor.add_node(node)
    from nav_msgs.msg import Odometry
    got = []
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    # --settle 0.05, not the default 5 ms: across processes the replay paces by a wall-clock pause
    # after each publish, and on a loaded machine (two test workers, load 5) this listener once took
    # a state after the next /clock had arrived.
    proc = subprocess.Popen([sys.executable, '-m', 'blimp_learning.apps.cli', 'replay', str(tmp_path / 'run'),
                             '--topics', STATE, '--wait-subscribers', '60', '--settle', '0.05'],
                            env=env, stderr=subprocess.PIPE, text=True)
    try:
        # The replay waits for a subscriber on the bag's topics, not on /clock: subscribe to the state
        # only once this node's /clock subscription sees the replay's publisher, or the first state
        # can arrive before any /clock (once under load: the first state at time 0).
        deadline = time.monotonic() + 60
        while node.count_publishers(CLOCK) == 0 and proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        node.create_subscription(Odometry, STATE, lambda m: got.append(
            (m.pose.pose.position.z, node.get_clock().now().nanoseconds)), 100)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 10.0
        while len(got) < 30 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        err = proc.stderr.read()
    finally:
        proc.kill()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert proc.returncode == 0, err
    assert 'replayed 30 messages' in err
    assert [z for z, _ in got] == [0.01 * k for k in range(30)]
    assert [c for _, c in got] == [(k + 1) * DT_NS for k in range(30)]


def test_replay_into_a_namespace_publishes_the_contract_topics_there(graph, recorded):
    """relative=True (the CLI's --namespace): /blimp/state of the bag goes to /blimp2/blimp/state."""
    from rclpy.node import Node

    from blimp_learning.contract import relative_in_bag
    from blimp_learning.ros.replay import BagPlayer, spin_until_idle
    moved = ['/blimp2' + t for t in (STATE, COMMAND)]
    _, got = listener(graph, 'in_blimp2', (STATE, COMMAND))   # the root names: must stay silent
    node = graph.add(Node('player', namespace='/blimp2', context=graph.context))
    player = BagPlayer(node, recorded, topics=[STATE, COMMAND, DIAGNOSTICS], relative=True,
                       spin=lambda: spin_until_idle(graph.executor))
    assert sorted(p.topic_name for p in player.publishers.values()) == sorted(moved + [DIAGNOSTICS])
    assert relative_in_bag('/blimp2/blimp/state') == relative_in_bag(STATE) == 'blimp/state'
    assert relative_in_bag('/other/topic') == '/other/topic' and relative_in_bag(CLOCK) == CLOCK
    probe = graph.add(Node('probe2', context=graph.context))
    seen = []
    from std_msgs.msg import Float64MultiArray
    probe.create_subscription(Float64MultiArray, moved[1], seen.append, 10)
    assert player.wait_for_subscribers(10.0, [COMMAND]) == []
    player.play()
    assert len(seen) == 100 and got == []
