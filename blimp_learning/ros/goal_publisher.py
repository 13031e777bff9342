"""The demo's operator: goal heights on blimp/goal from inside a graph (``blimp demo --goals``).

What a joystick node, rqt or Foxglove does on the robot: a geometry_msgs/PointStamped with the
height in z (frame ``map``, the state's), relative to the namespace, NaN to cancel.
"""
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.parameter import Parameter

from blimp_learning.contract import GOAL, STATE_FRAME, relative
from blimp_learning.ros.parameters import STATE_QOS


class GoalPublisher(Node):
    """Publishes goal heights on blimp/goal, stamped on the graph's clock (sim time)."""

    def __init__(self, **kwargs):
        super().__init__('blimp_goal_publisher', **kwargs)
        self.pub = self.create_publisher(PointStamped, relative(GOAL), STATE_QOS)

    def send(self, z: float) -> None:
        """Ask for height z [m] (NaN: cancel the goal)."""
        msg = PointStamped()
        msg.header.frame_id = STATE_FRAME
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.point.z = float(z)
        self.pub.publish(msg)


def attach(graph) -> GoalPublisher:
    """A GoalPublisher on ``graph``'s (ros.graph.LockstepGraph) context, destroyed with the graph."""
    node = GoalPublisher(context=graph.context, parameter_overrides=[Parameter('use_sim_time', value=True)])
    graph.nodes.append(node)
    return node
