"""Shared fixtures: one rclpy Context per test on its own DDS domain (DESIGN.md section 6)."""
import os
import time

import pytest

# In-process tests never need discovery beyond this process; set before any rclpy import.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'


@pytest.fixture
def ros_domain():
    """A DDS domain id no other test on this machine holds."""
    from domain_coordinator import domain_id
    with domain_id() as did:
        yield int(did)


@pytest.fixture
def ros_context(ros_domain):
    """A fresh rclpy Context initialised on a private domain, shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    yield context
    context.try_shutdown()


class Graph:
    """Nodes on one SingleThreadedExecutor, torn down in the order that works here."""

    def __init__(self, context):
        from rclpy.executors import SingleThreadedExecutor
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate, timeout: float = 10.0, step: float = 0.01) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` wall seconds pass; return it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return bool(predicate())

    def close(self):
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()


@pytest.fixture
def graph(ros_context):
    """A Graph bound to this test's context."""
    g = Graph(ros_context)
    yield g
    g.close()
