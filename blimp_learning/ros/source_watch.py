"""The ROS side of ``sources``: list a topic's publishers from the graph, on a steady timer.

A node that must hear a topic from exactly one source (the sim on the motor command, the
controller and the learner on the state, the controller on the learner's topics) creates a
SourceWatch over its subscriptions. Every ``period`` wall seconds (steady clock: a paused
/clock must not stop the check, and a fast sim must not multiply it) it asks the graph for
the publishers of each topic, feeds ``SourceGuard``, calls ``on_check`` and, on a change,
logs and publishes an ERROR (or, once resolved, OK) status on /diagnostics naming the
nodes; while a topic has more than one publisher the ERROR is repeated at every check.
"""
from typing import Callable, Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from blimp_learning.contract import hardware_id
from blimp_learning.sources import Publisher, SourceGuard, node_name

LEVELS = {'OK': DiagnosticStatus.OK, 'ERROR': DiagnosticStatus.ERROR}


def publishers(node: Node, topics: Sequence[str]) -> Dict[str, List[Publisher]]:
    """The publishers the graph lists now for each (fully qualified) topic name."""
    return {topic: [Publisher(node_name(info.node_namespace, info.node_name),
                              bytes(info.endpoint_gid).hex())
                    for info in node.get_publishers_info_by_topic(topic)]
            for topic in topics}


class SourceWatch:
    """Checks that each of ``subscriptions``' topics has one publisher; see the module docstring.

    ``status_name``: the DiagnosticStatus name. ``on_check(guard, changes)`` runs after every
    look, with the verdicts that changed (``SourceGuard.check``), before the status is
    published. Topic names come from the subscriptions themselves, so they are resolved with
    the node's namespace and remappings.
    """

    def __init__(self, node: Node, subscriptions: Sequence, status_name: str, period: float,
                 on_check: Optional[Callable[[SourceGuard, list], None]] = None, diag_pub=None):
        self.node = node
        self.topics = [sub.topic_name for sub in subscriptions]
        self.guard = SourceGuard(self.topics)
        self.status_name = status_name
        self.on_check = on_check
        self.diag_pub = diag_pub or node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.timer = node.create_timer(period, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self) -> None:
        """One look at the graph: update the guard, react to a change, report."""
        changes = self.guard.check(publishers(self.node, self.topics))
        log = self.node.get_logger()
        for topic, intrusion in changes:
            if intrusion is None:
                log.info(f'one publisher on {topic} again: resuming')
            else:
                log.error(f'{intrusion.describe()}: holding the safe behaviour')
        if self.on_check is not None:
            self.on_check(self.guard, changes)
        if changes or self.guard.holding:
            level, message, values = self.guard.report()
            msg = DiagnosticArray(status=[DiagnosticStatus(
                level=LEVELS[level], name=self.status_name, message=message,
                hardware_id=hardware_id(self.node.get_namespace()),
                values=[KeyValue(key=k, value=v) for k, v in values.items()])])
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.diag_pub.publish(msg)
