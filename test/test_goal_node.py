"""The goal topic through real nodes: clipped and warned, NaN cancels, namespaced, no dropped command."""
import math

import numpy as np
from config_copy import ROOT
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from blimp_learning.ros import msgs
from blimp_learning.ros.graph import build_graph
from blimp_learning.ros.learner_node import LearnerNode
from blimp_learning.ros.parameters import LATCHED_QOS, STATE_QOS

CONFIG = ROOT / 'config'


def goal_msg(z: float, frame: str = 'map') -> PointStamped:
    msg = PointStamped()
    msg.header.frame_id = frame
    msg.point.z = z
    return msg


class Operator:
    """Publishes goals in a namespace and hears that namespace's targets and learner statuses."""

    def __init__(self, graph, ns=''):
        self.node = graph.add(Node(f'operator{ns.replace("/", "_")}', context=graph.context))
        self.goal = self.node.create_publisher(PointStamped, f'{ns}/blimp/goal', STATE_QOS)
        self.targets, self.statuses = [], []
        self.node.create_subscription(Float64MultiArray, f'{ns}/blimp/learner/target',
                                      lambda m: self.targets.append(msgs.target_from_msg(m)), LATCHED_QOS)
        hw = ns.strip('/') or 'blimp'
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.statuses.extend(dict((kv.key, kv.value) for kv in s.values) for s in m.status
                                           if s.name == 'blimp_learning/learner' and s.hardware_id == hw), 50)


def learner(graph, ns='', **params):
    params = {'inline_cycle': True, 'retrain_period': 0.2, 'model_map': False, **params}
    return graph.add(LearnerNode(context=graph.context, namespace=ns or None,
                                 parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))


class Warnings:
    """Stands in for the learner's rate-limited logger's rclpy logger: keeps the warnings."""

    def __init__(self, logger):
        self.lines, self._logger = [], logger

    def warning(self, line):
        self.lines.append(line)

    def __getattr__(self, name):
        return getattr(self._logger, name)


def test_a_goal_outside_the_box_is_clipped_and_warned_and_nan_cancels(graph):
    node = learner(graph)
    node.log.logger = warnings = Warnings(node.log.logger)
    op = Operator(graph)
    assert graph.spin_until(lambda: op.goal.get_subscription_count() > 0, 10)
    op.goal.publish(goal_msg(2.5))
    assert graph.spin_until(lambda: op.targets and op.targets[-1][2][0] == 1.0, 10)
    _, _, s_star, a_star = op.targets[-1]
    np.testing.assert_array_equal(s_star, [1.0, 0.0])          # the box's ceiling, at rest
    assert a_star[0] == node.learner.trim
    assert any('goal z 2.5 m outside' in w and 'clipped to 1 m' in w for w in warnings.lines)
    assert graph.spin_until(lambda: any(s.get('mode') == 'goal' for s in op.statuses), 10)
    status = next(s for s in op.statuses if s.get('mode') == 'goal')
    assert float(status['goal_height']) == 1.0 and math.isfinite(float(status['trim']))
    op.goal.publish(goal_msg(float('nan')))
    assert graph.spin_until(lambda: node.learner.goal is None, 10)
    n = len(op.statuses)
    assert graph.spin_until(lambda: len(op.statuses) > n + 1 and op.statuses[-1].get('mode') == 'explore', 10)
    assert op.targets[-1][2][0] != 1.0 or op.targets[-1][2][1] != 0.0   # an exploration target again
    assert node.learner.counts['goals_cancelled'] == 1


def test_two_blimps_two_goals_each_in_its_namespace(graph):
    nodes = {ns: learner(graph, ns) for ns in ('/blimp1', '/blimp2')}
    ops = {ns: Operator(graph, ns) for ns in nodes}
    assert graph.spin_until(lambda: all(o.goal.get_subscription_count() == 1 for o in ops.values()), 10)
    for ns, z in (('/blimp1', 0.5), ('/blimp2', -0.3)):
        ops[ns].goal.publish(goal_msg(z))
    assert graph.spin_until(lambda: nodes['/blimp1'].learner.goal and nodes['/blimp2'].learner.goal, 10)
    assert nodes['/blimp1'].learner.goal.h == 0.5 and nodes['/blimp2'].learner.goal.h == -0.3
    goals = {'/blimp1': 0.5, '/blimp2': -0.3}
    for ns, z in goals.items():
        other = next(g for o, g in goals.items() if o != ns)
        assert graph.spin_until(lambda ns=ns, z=z: ops[ns].targets and ops[ns].targets[-1][2][0] == z, 10)
        assert all(t[2][0] != other for t in ops[ns].targets)   # never the other blimp's goal
        ends = ops[ns].node.get_subscriptions_info_by_topic(f'{ns}/blimp/goal')
        assert [e.node_namespace for e in ends] == [ns]
    assert ops['/blimp1'].node.get_subscriptions_info_by_topic('/blimp/goal') == []


def test_a_mode_switch_drops_no_command(graph, tmp_path):
    """Through the lockstep loop: every state after the first model gets its command, none the safe one."""
    nodes = build_graph(graph.context, CONFIG, None, 3)
    for n in nodes:
        graph.add(n)
    sim, lrn, controller = nodes
    op = Operator(graph)
    assert graph.spin_until(lambda: sim.sim.t >= 20.0, 120)
    states0, fallbacks0 = controller.counts['received_state'], _fallbacks(controller)
    for k, z in enumerate((0.4, float('nan'), -0.3, 0.2, float('nan'))):
        op.goal.publish(goal_msg(z))
        assert graph.spin_until(lambda k=k: sim.sim.t >= 20.0 + 8.0 * (k + 1), 120)
    assert lrn.learner.counts['goals'] == 3 and lrn.learner.counts['goals_cancelled'] == 2
    assert _fallbacks(controller) == fallbacks0            # never the safe command across the switches
    states = controller.counts['received_state'] - states0
    assert states >= 150 and controller.counts['commands'] == controller.counts['received_state']


def _fallbacks(controller):
    return {k: v for k, v in controller.counts.items() if k.startswith('fallback')}
