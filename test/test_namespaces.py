"""Two blimps on one domain: two whole loops (sim, learner, controller) in /blimp1 and /blimp2.

Every node uses relative topic names, so a namespace moves a whole loop. The loops see each
other (one context, one domain) but must not hear each other: each learner's transitions are
made of its own sim's states, and every contract topic of a namespace has only that
namespace's nodes on it. The two sims have different physics (thrust and lift), so a mixed-up
stream would also break the pairing. A recorder in /blimp2 with its default topic list records
/blimp2's topics. Wall time (no /clock: it is global, two sims cannot both own it).
"""
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile

from blimp_learning.bag.reader import open_bag
from blimp_learning.contract import hardware_id
from blimp_learning.ros import msgs
from blimp_learning.ros.controller_node import ControllerNode
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import STATE_QOS
from blimp_learning.ros.recorder_node import RecorderNode
from blimp_learning.ros.sim_node import BlimpSimNode, parameter_overrides_from_yaml

CONFIG = Path(__file__).resolve().parents[1] / 'config'
PHYSICS = {'/blimp1': {'k_T': 0.3, 'L0': 0.02, 'seed': 1}, '/blimp2': {'k_T': 0.6, 'L0': -0.03, 'seed': 2}}
CONTRACT_TOPICS = ('blimp/state', 'blimp/motor_cmd', 'blimp/learner/target', 'blimp/learner/jacobians',
                   'blimp/learner/model_map')
#: The state's QoS with a history no backlog of a loaded machine fills: the probe must hear every state.
PROBE_QOS = QoSProfile(history=STATE_QOS.history, depth=1000, reliability=STATE_QOS.reliability,
                       durability=STATE_QOS.durability)
#: Wall seconds a wait may take (each returns as soon as its condition holds); the test's own timeout.
DEADLINE, TIMEOUT = 240.0, 600


def params(file, node, **extra):
    from rclpy.parameter import Parameter
    return parameter_overrides_from_yaml(str(CONFIG / file), node) + [
        Parameter(k, value=v) for k, v in extra.items()]


def loop(graph, ns):
    """The three nodes of one blimp in namespace ``ns``, on wall time, the sim 8× real time."""
    ctx = graph.context
    sim = graph.add(BlimpSimNode(context=ctx, namespace=ns, parameter_overrides=params(
        'sim.yaml', 'blimp_sim_node', lockstep=True, real_time_factor=8.0, wait_for_subscribers=2,
        **PHYSICS[ns])))
    learner = graph.add(LearnerNode(context=ctx, namespace=ns, parameter_overrides=params(
        'learner.yaml', 'blimp_learner_node', inline_cycle=True, retrain_period=0.5, seed=0)))
    controller = graph.add(ControllerNode(context=ctx, namespace=ns, parameter_overrides=params(
        'controller.yaml', 'blimp_controller_node')))
    return sim, learner, controller


@pytest.mark.timeout(TIMEOUT)
def test_two_namespaces_run_two_loops_without_cross_talk(graph, tmp_path):
    loops = {ns: loop(graph, ns) for ns in PHYSICS}
    recorder = graph.add(RecorderNode(context=graph.context, namespace='/blimp2', parameter_overrides=params(
        'recorder.yaml', 'blimp_recorder_node', output_dir=str(tmp_path / 'bag2'))))
    states = {ns: set() for ns in PHYSICS}
    probe = graph.add(Node('probe', context=graph.context))
    statuses = set()
    probe.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: statuses.update((s.name, s.hardware_id) for s in m.status), 10)
    for ns in PHYSICS:
        probe.create_subscription(Odometry, f'{ns}/blimp/state',
                                  lambda m, ns=ns: states[ns].add(tuple(msgs.state_from_msg(m)[1])),
                                  PROBE_QOS)

    def learned_enough():
        return all(len(lrn.learner.buffer) >= 40 and lrn.last_publication is not None
                   for _, lrn, _ in loops.values())

    assert graph.spin_until(learned_enough, timeout=DEADLINE), {
        ns: (len(lrn.learner.buffer), dict(lrn.pairer.rejected)) for ns, (_, lrn, _) in loops.items()}
    # Stop both sims, then wait until the probe has heard the last state each published: the
    # learner, controller and recorder hear a state in the same executor and may handle the
    # newest ones before the probe does (on a loaded machine, a cycle's worth of them).
    for sim, _, _ in loops.values():
        graph.executor.remove_node(sim)

    def all_heard():
        return all(tuple(sim.sim.observed) in states[ns] and ctrl.counts['received_target'] >= 1
                   and ('blimp_learning/learner', hardware_id(ns)) in statuses
                   for ns, (sim, _, ctrl) in loops.items())

    assert graph.spin_until(all_heard, timeout=DEADLINE)
    recorder.close_bag()

    for ns, (sim, learner, controller) in loops.items():
        other = next(o for o in PHYSICS if o != ns)
        assert sim.state_pub.topic_name == f'{ns}/blimp/state'
        for topic in CONTRACT_TOPICS:
            ends = probe.get_publishers_info_by_topic(f'{ns}/{topic}') + \
                probe.get_subscriptions_info_by_topic(f'{ns}/{topic}')
            assert {e.node_namespace for e in ends} - {'/'} == {ns}, (topic, ends)
        # Each transition is two consecutive states of this blimp's own sim, none of the other's.
        ends = {tuple(s) for tr in learner.learner.buffer for s in (tr.s, tr.s_next)}
        assert ends <= states[ns]
        assert not ends & states[other]
        assert not learner.pairer.rejected.get('period')
        assert controller.counts['received_target'] >= 1 and controller.counts['commands'] > 0
    assert len(states['/blimp1'] & states['/blimp2']) == 0
    # On the global /diagnostics each status names its blimp.
    assert {('blimp_learning/learner', 'blimp1'), ('blimp_learning/learner', 'blimp2')} <= statuses
    assert {hw for _, hw in statuses} == {'blimp1', 'blimp2'}

    bag = open_bag(tmp_path / 'bag2')
    assert {'/blimp2/blimp/state', '/blimp2/blimp/motor_cmd', '/blimp2/blimp/learner/target',
            '/blimp2/blimp/learner/jacobians', '/blimp2/blimp/contact', '/blimp2/blimp/learner/model_map',
            '/diagnostics',
            '/clock'} == set(bag.topics)
    recorded = {tuple(msgs.state_from_msg(m)[1]) for m in _decoded(bag, '/blimp2/blimp/state')}
    assert recorded and recorded <= states['/blimp2']


def _decoded(bag, topic):
    from rclpy.serialization import deserialize_message
    return [deserialize_message(bytes(m.data), Odometry) for m in bag.messages([topic])]
