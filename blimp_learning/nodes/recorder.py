"""blimp_recorder_node: subscribe raw to the contract topics and write a rosbag2 MCAP bag.

Thin shell over ``blimp_learning.bag.writer``: each callback hands the serialized bytes and
the node's clock (sim time under ``use_sim_time``) to the BagWriter. SIGINT and SIGTERM stop
spinning, drain what DDS already delivered, and close the bag (summary and metadata.yaml).
"""
import importlib
import sys
import time
from dataclasses import replace
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, TimeoutException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from blimp_learning.bag.writer import DEFAULT_CHUNK_SIZE, BagWriteError, BagWriter
from blimp_learning.contract import CONTRACT, TopicSpec, relative, topic_spec
from blimp_learning.node_main import STOP_POLL_S, ros_session
from blimp_learning.source_watch import publishers
from blimp_learning.sources import CUSTOM_DATA_KEY, SourceLog


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type``."""
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def subscription_qos(spec: TopicSpec, depth: int) -> QoSProfile:
    """QoS compatible with the offered one: same reliability and durability, a deeper queue."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depth, spec.qos.depth),
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE))


def default_output_dir() -> str:
    """bags/blimp_YYYY_MM_DD-HH_MM_SS under the current directory."""
    return str(Path('bags') / time.strftime('blimp_%Y_%m_%d-%H_%M_%S'))


class RecorderNode(Node):
    """Records every topic of ``topics`` into the bag at ``output_dir``.

    Parameters: ``output_dir`` ('' = timestamped folder under bags/), ``topics`` (contract
    names or ``name:pkg/msg/Type``; relative ones resolve in the node's namespace and the bag
    holds the resolved names, so in /blimp2 the default records /blimp2/blimp/state),
    ``chunk_size`` [bytes], ``flush_period`` [s of wall time, 0 = only at chunk_size], ``fsync``,
    ``queue_depth``, ``source_check_period`` [s of wall
    time between looks at each topic's publishers, 0 = off; the nodes seen go into
    metadata.yaml's ``custom_data``, see ``sources.SourceLog``]. All are read once at start-up, so
    they are read-only: a run-time change is refused with the reason, not silently ignored.
    A bad value is a BagWriteError naming the parameter.
    """

    def __init__(self, **kwargs):
        super().__init__('blimp_recorder_node', **kwargs)
        fixed = ParameterDescriptor(read_only=True)
        self.declare_parameter('output_dir', '', fixed)
        self.declare_parameter('topics', [relative(name) for name in CONTRACT], fixed)
        self.declare_parameter('chunk_size', DEFAULT_CHUNK_SIZE, fixed)
        self.declare_parameter('flush_period', 1.0, fixed)
        self.declare_parameter('fsync', False, fixed)
        self.declare_parameter('queue_depth', 1000, fixed)
        self.declare_parameter('source_check_period', 1.0, fixed)
        for name, lowest, why in (('chunk_size', 1, 'must be positive'),
                                  ('flush_period', 0, 'must be non-negative (0 = commit only at chunk_size)'),
                                  ('queue_depth', 1, 'must be at least 1'),
                                  ('source_check_period', 0, 'must be non-negative (0 = off)')):
            if not self.get_parameter(name).value >= lowest:
                raise BagWriteError(f'parameter {name}: {why}')
        output = self.get_parameter('output_dir').value or default_output_dir()
        try:
            specs = [replace(spec, name=self.resolve_topic_name(spec.name))
                     for spec in map(topic_spec, self.get_parameter('topics').value)]
        except (ValueError, RuntimeError) as exc:   # RuntimeError: rcl's name validation
            raise BagWriteError(f'parameter topics: {exc}') from None
        self.writer = BagWriter(output, specs, chunk_size=self.get_parameter('chunk_size').value,
                                fsync=self.get_parameter('fsync').value).open()
        self.failed = False
        self.received = {spec.name: 0 for spec in specs}
        depth = self.get_parameter('queue_depth').value
        self._resolved = {}      # bag topic name -> the name the subscription resolved to
        for spec in specs:
            sub = self.create_subscription(
                message_class(spec.msgtype), spec.name,
                lambda data, topic=spec.name: self._on_message(topic, data),
                subscription_qos(spec, depth), raw=True)
            self._resolved[spec.name] = sub.topic_name
        self.sources = SourceLog()
        check = self.get_parameter('source_check_period').value
        if check > 0:
            self.create_timer(check, self.look_at_sources, clock=Clock(clock_type=ClockType.STEADY_TIME))
        period = self.get_parameter('flush_period').value
        if period > 0:
            # Wall time: under sim time a paused /clock must not stop the crash-safety flush.
            self.create_timer(period, self._flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'recording {len(specs)} topics to {self.writer.path}')

    def _on_message(self, topic: str, data: bytes) -> None:
        self.received[topic] += 1
        if self.writer.is_open:
            self._guard(self.writer.write, topic, self.get_clock().now().nanoseconds, data)

    def look_at_sources(self) -> None:
        """Log the publishers of every recorded topic now (node clock, like the bag's stamps)."""
        seen = publishers(self, list(self._resolved.values()))
        t = self.get_clock().now().nanoseconds * 1e-9
        self.sources.observe(t, {topic: seen[name] for topic, name in self._resolved.items()})

    def _flush(self) -> None:
        if self.writer.is_open:
            self._guard(self.writer.flush)

    def _guard(self, action, *args) -> None:
        try:
            action(*args)
        except BagWriteError as exc:
            self.failed = True
            self.get_logger().warning(str(exc))

    def close_bag(self) -> None:
        """Close the bag and log what it holds."""
        was_open = self.writer.is_open
        if was_open and self.get_parameter('source_check_period').value > 0:
            if self.context.ok():
                self.look_at_sources()
            self.writer.custom_data[CUSTOM_DATA_KEY] = self.sources.to_json()
        try:
            self.writer.close()
        except BagWriteError as exc:
            self.failed = True
            self.get_logger().error(str(exc))
            return
        if was_open:
            counts = ', '.join(f'{k} {v}' for k, v in self.writer.counts.items() if v)
            self.get_logger().info(f'closed {self.writer.path}: {self.writer.message_count} messages'
                                   f'{" (" + counts + ")" if counts else ""}')


def _drain(executor, limit: int = 100000) -> None:
    """Run the callbacks of messages DDS already delivered, then return."""
    for _ in range(limit):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ExternalShutdownException):
            return
        handler()


def main(args=None) -> int:
    """Run the recorder until SIGINT/SIGTERM or a write failure; return the exit code."""
    # Our own stop handling (not rclpy's): the context must stay alive to drain and close the bag.
    with ros_session(args) as (stop, executor):
        try:
            node = RecorderNode()
        except BagWriteError as exc:
            print(f'blimp_recorder_node: {exc}', file=sys.stderr)
            return 1
        executor.add_node(node)
        try:
            while not stop and not node.failed:
                executor.spin_once(timeout_sec=STOP_POLL_S)
            if not node.failed:
                _drain(executor)
            node.close_bag()
            return 1 if node.failed else 0
        except ExternalShutdownException:
            node.close_bag()
            return 0


if __name__ == '__main__':
    sys.exit(main())
