"""The recorder node's settings, without rclpy: the parameters of blimp_recorder_node and their validation."""
from dataclasses import dataclass

from blimp_learning.bag.writer import DEFAULT_CHUNK_SIZE, TYPESTORE
from blimp_learning.contract import CONTRACT, relative, topic_spec
from blimp_learning.params.rules import run_checks, timer_period

MAX_CHUNK_SIZE = 1 << 30      # bytes: a chunk is held in memory until committed
MAX_QUEUE_DEPTH = 1_000_000   # messages per subscription queue


@dataclass(frozen=True)
class RecorderConfig:
    """Parameters of the recorder node; all read once at start-up (read-only)."""

    output_dir: str = ''              # '' = a timestamped folder under bags/
    topics: tuple = tuple(relative(name) for name in CONTRACT)   # contract names or name:pkg/msg/Type
    chunk_size: int = DEFAULT_CHUNK_SIZE   # bytes
    flush_period: float = 1.0         # s of wall time; 0 = commit only at chunk_size
    fsync: bool = False
    queue_depth: int = 1000
    # s of wall time between looks at each topic's publishers, 0 = off; the nodes seen go into
    # metadata.yaml's custom_data (sources.SourceLog)
    source_check_period: float = 1.0

    def specs(self) -> list:
        """The TopicSpec of every entry of ``topics``; ValueError naming the bad one."""
        return [topic_spec(entry) for entry in self.topics]

    def validate(self) -> 'RecorderConfig':
        """Raise ValueError naming the first bad parameter; return self.

        A topic's message type must be one the bag can describe (the writer's type store); the
        node also imports its message class.
        """
        run_checks([
            ('chunk_size', lambda: 1 <= self.chunk_size <= MAX_CHUNK_SIZE,
             f'must be in [1, {MAX_CHUNK_SIZE}]'),
            timer_period('flush_period', self.flush_period, off=True),
            ('queue_depth', lambda: 1 <= self.queue_depth <= MAX_QUEUE_DEPTH,
             f'must be in [1, {MAX_QUEUE_DEPTH}]'),
            timer_period('source_check_period', self.source_check_period, off=True),
            ('topics', lambda: len(self.topics) > 0, 'must name at least one topic (got none)')])
        try:
            specs = self.specs()
        except ValueError as exc:
            raise ValueError(f'parameter topics: {exc}') from None
        for spec in specs:
            if spec.msgtype not in TYPESTORE.types:
                raise ValueError(f'parameter topics: unknown message type ({spec.msgtype})')
        return self

