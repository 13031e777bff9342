"""Shared fixtures: one rclpy Context per test on its own DDS domain (docs/architecture.md §9)."""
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


def _context(domain: int):
    """A fresh rclpy Context initialised on ``domain``, shut down afterwards (a generator)."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    yield context
    context.try_shutdown()


@pytest.fixture
def ros_context(ros_domain):
    """A fresh rclpy Context initialised on a private domain, shut down afterwards."""
    yield from _context(ros_domain)


@pytest.fixture
def localhost_context(ros_domain, monkeypatch):
    """A Context that discovers other processes on this host (subprocess tests)."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    yield from _context(ros_domain)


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


@pytest.fixture
def localhost_graph(localhost_context):
    """A Graph in this process that discovers the subprocesses (LOCALHOST, their domain)."""
    g = Graph(localhost_context)
    yield g
    g.close()
