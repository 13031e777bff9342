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

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from blimp_learning.bag.recorder_config import RecorderConfig
from blimp_learning.bag.writer import BagWriteError, BagWriter
from blimp_learning.contract import CLOCK, TopicSpec
from blimp_learning.ros.node_main import run_node
from blimp_learning.ros.parameters import ConfigError, declare_config
from blimp_learning.ros.source_watch import publishers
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

    Parameters: the fields of RecorderConfig (relative topic names resolve in the node's
    namespace and the bag holds the resolved names, so in /blimp2 the default records
    /blimp2/blimp/state). All are read once at start-up, so they are read-only: a
    run-time change is refused with the reason, not silently ignored. A bad value is a
    BagWriteError naming the parameter.
    """

    def __init__(self, **kwargs):
        super().__init__('blimp_recorder_node', **kwargs)
        try:
            config = declare_config(self, RecorderConfig, read_only=True)
            specs = [replace(spec, name=self.resolve_topic_name(spec.name)) for spec in config.specs()]
            for spec in specs:
                message_class(spec.msgtype)
        except ConfigError as exc:
            raise BagWriteError(str(exc)) from None
        except (ImportError, AttributeError) as exc:
            raise BagWriteError(f'parameter topics: unknown message type ({exc})') from None
        except RuntimeError as exc:   # rcl's name validation
            raise BagWriteError(f'parameter topics: {exc}') from None
        self.config = config
        output = config.output_dir or default_output_dir()
        self.writer = BagWriter(output, specs, chunk_size=config.chunk_size, fsync=config.fsync).open()
        self.failed = False
        self.received = {spec.name: 0 for spec in specs}
        self._held_clock = None   # (node clock ns, bytes) of the last /clock, written by _on_message
        self._resolved = {}      # bag topic name -> the name the subscription resolved to
        for spec in specs:
            sub = self.create_subscription(
                message_class(spec.msgtype), spec.name,
                lambda data, topic=spec.name: self._on_message(topic, data),
                subscription_qos(spec, config.queue_depth), raw=True)
            self._resolved[spec.name] = sub.topic_name
        self.sources = SourceLog()
        if config.source_check_period > 0:
            self.create_timer(config.source_check_period, self.look_at_sources,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        if config.flush_period > 0:
            # Wall time: under sim time a paused /clock must not stop the crash-safety flush.
            self.create_timer(config.flush_period, self._flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'recording {len(specs)} topics to {self.writer.path}')

    def _on_message(self, topic: str, data: bytes) -> None:
        """Write a message at the node's clock; /clock after the other messages of its instant.

        Under sim time a node's cycle at t sees the state stamped t (the sim publishes both at
        once); ``blimp replay`` publishes in recording order, so /clock t must follow that state.
        The SingleThreadedExecutor happened to run this node's state callback first, the
        EventsExecutor runs them in arrival order: /clock waits for the first later message.
        """
        self.received[topic] += 1
        if not self.writer.is_open:
            return
        now = self.get_clock().now().nanoseconds
        if topic == CLOCK or (self._held_clock is not None and self._held_clock[0] < now):
            self._write_held_clock()
        if topic == CLOCK:
            self._held_clock = (now, data)
        else:
            self._guard(self.writer.write, topic, now, data)

    def _write_held_clock(self) -> None:
        if self._held_clock is not None and self.writer.is_open:
            self._guard(self.writer.write, CLOCK, *self._held_clock)
        self._held_clock = None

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

    drain_on_stop = True   # what DDS delivered before the stop belongs in the bag

    def close(self) -> None:
        """Close the bag (the entry point's shutdown)."""
        self.close_bag()

    def close_bag(self) -> None:
        """Close the bag and log what it holds."""
        was_open = self.writer.is_open
        if was_open and self.config.source_check_period > 0:
            if self.context.ok():
                self.look_at_sources()
            self.writer.custom_data[CUSTOM_DATA_KEY] = self.sources.to_json()
        self._write_held_clock()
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


def main(args=None) -> int:
    """Run the recorder until SIGINT/SIGTERM or a write failure; return the exit code."""
    # Our own stop handling (not rclpy's): the context must stay alive to drain and close the bag.
    return run_node(RecorderNode, args, prog='blimp_recorder_node', config_errors=(BagWriteError,))


if __name__ == '__main__':
    sys.exit(main())
