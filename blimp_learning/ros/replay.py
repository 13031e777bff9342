"""`blimp replay BAG`: publish a recorded bag in lockstep, with /clock from its timestamps.

Lockstep (docs/architecture.md §8): for each message in recording order the player first
publishes /clock at the message's bag time, then the message, and after each publish waits
until every matched reliable subscriber has acknowledged it (``wait_for_all_acked``) and runs
``spin`` (in-process: the shared executor until idle), so a node started with
``use_sim_time`` sees the recorded sequence with the recorded clock. Across processes
FastDDS acknowledges only with its periodic heartbeat (about 3 s, measured), far too slow to
wait for per message, so the CLI paces instead: it pauses ``--settle`` seconds after each
publish (an acknowledged sample is not yet a processed one anyway). Transient-local topics
are re-published transient_local, so late joiners still get the last target and Jacobians.
Recorded /clock messages are not re-published while the player drives /clock itself.
"""
import sys
import time
from typing import Callable, Dict, Optional, Sequence

from blimp_learning.bag.scan import Bag, BagError, BagMessage, open_bag
from blimp_learning.contract import CLOCK, relative_in_bag


def spin_until_idle(executor, limit: int = 10000) -> int:
    """Run ready callbacks of ``executor`` until none is ready; return how many ran."""
    from rclpy.executors import TimeoutException
    for n in range(limit):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            return n
        handler()
        if handler.exception() is not None:
            raise handler.exception()
    return limit


class BagPlayer:
    """Publishes a bag through ``node``: ``step()`` one message, ``play()`` all of them.

    ``topics``: the topics to publish (default all but /clock). ``clock``: publish /clock at
    each message's bag time. ``rate``: real-time factor for pacing (None = as fast as
    lockstep allows). ``spin``: called after each publish to let subscribers run (in-process
    tests pass ``lambda: spin_until_idle(executor)``). ``ack_timeout`` [s]: how long to wait
    for reliable subscribers' acknowledgements (0 = do not wait). ``settle`` [s]: pause after
    each publish, for subscribers in other processes. ``relative``: publish the contract topics
    under their relative names, in ``node``'s namespace, whatever namespace they were recorded
    in (default: the names as recorded).
    """

    def __init__(self, node, bag: Bag, topics: Optional[Sequence[str]] = None, clock: bool = True,
                 rate: Optional[float] = None, spin: Optional[Callable[[], object]] = None,
                 ack_timeout: float = 1.0, settle: float = 0.0, relative: bool = False):
        from rclpy.duration import Duration
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from blimp_learning.ros.parameters import rclpy_qos
        from blimp_learning.ros.recorder_node import message_class
        if rate is not None and rate <= 0:
            raise ValueError(f'rate must be positive, got {rate}')
        if topics is None:
            topics = [t for t in bag.topics if not (clock and t == CLOCK)]
        unknown = [t for t in topics if t not in bag.topics]
        if unknown:
            raise BagError(f'{bag.path}: no topic {", ".join(unknown)} in the bag '
                           f'(bag has: {", ".join(sorted(bag.topics))})')
        if clock and CLOCK in topics:
            raise BagError(f'{bag.path}: cannot replay the recorded {CLOCK} while publishing '
                           f'{CLOCK} from timestamps; use clock=False')
        self.node, self.bag, self.rate, self.settle = node, bag, rate, settle
        self.spin = spin or (lambda: None)
        self._ack_timeout = Duration(seconds=ack_timeout)
        self.publishers: Dict[str, object] = {}
        for name in topics:
            topic = bag.topics[name]
            try:
                cls = message_class(topic.msgtype)
            except (ImportError, AttributeError, ValueError):
                raise BagError(f'{bag.path}: cannot replay {name}: message type {topic.msgtype} '
                               f'is not installed') from None
            qos = rclpy_qos(topic.qos[0], depth_min=1) if topic.qos else 10
            self.publishers[name] = node.create_publisher(
                cls, relative_in_bag(name) if relative else name, qos)
        self._clock_msg = Clock
        self.clock_pub = (node.create_publisher(
            Clock, CLOCK, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
            if clock else None)
        self._messages = bag.messages(list(self.publishers))
        self.published = 0
        self.last_time_ns: Optional[int] = None
        self._wall0: Optional[float] = None
        self._t0: Optional[int] = None

    def wait_for_subscribers(self, timeout: float, topics: Optional[Sequence[str]] = None) -> list:
        """Spin until each of ``topics`` (default all) has a subscriber; return those without."""
        names = list(self.publishers) if topics is None else list(topics)
        deadline = time.monotonic() + timeout
        while True:
            missing = [n for n in names if self.publishers[n].get_subscription_count() == 0]
            if not missing or time.monotonic() >= deadline:
                return missing
            self.spin()
            time.sleep(0.01)

    def publish_clock(self, t_ns: int) -> None:
        """Publish /clock at ``t_ns`` and let subscribers take it."""
        if self.clock_pub is None:
            return
        msg = self._clock_msg()
        msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        self.clock_pub.publish(msg)
        self._deliver(self.clock_pub)

    def step(self) -> Optional[BagMessage]:
        """Publish the next message (after /clock at its time); None when the bag is done."""
        msg = next(self._messages, None)
        if msg is None:
            return None
        self._pace(msg.timestamp)
        self.publish_clock(msg.timestamp)
        pub = self.publishers[msg.topic]
        pub.publish(msg.data)  # serialized CDR bytes, published as they were recorded
        self._deliver(pub)
        self.published += 1
        self.last_time_ns = msg.timestamp
        return msg

    def play(self) -> int:
        """Publish every remaining message; return how many were published."""
        while self.step() is not None:
            pass
        return self.published

    def _deliver(self, pub) -> None:
        if self._ack_timeout.nanoseconds > 0:
            pub.wait_for_all_acked(self._ack_timeout)
        self.spin()
        if self.settle > 0:
            time.sleep(self.settle)

    def _pace(self, t_ns: int) -> None:
        if self.rate is None:
            return
        if self._wall0 is None:
            self._wall0, self._t0 = time.monotonic(), t_ns
        due = self._wall0 + (t_ns - self._t0) * 1e-9 / self.rate
        while (remaining := due - time.monotonic()) > 0:
            self.spin()
            time.sleep(min(remaining, 0.01))


# --- CLI -------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    """Arguments of `blimp replay`."""
    parser.add_argument('bag', help='bag directory (or its .mcap file)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='topics to publish (default: all recorded but /clock)')
    parser.add_argument('--rate', type=float, default=None,
                        help='real-time factor (default: as fast as lockstep allows)')
    parser.add_argument('--namespace', default=None, metavar='NS',
                        help='publish the contract topics in namespace NS (/ = the root) instead of '
                             'the one they were recorded in (/blimp2/blimp/state -> NS/blimp/state)')
    parser.add_argument('--no-clock', action='store_true',
                        help='do not publish /clock from the bag timestamps')
    parser.add_argument('--wait-subscribers', type=float, default=2.0, metavar='SEC',
                        help='wait up to SEC for subscribers before the first message (default 2)')
    parser.add_argument('--settle', type=float, default=0.005, metavar='SEC',
                        help='pause after each publish so subscribers in other processes run '
                             'their callbacks in order (default 0.005)')


def run(args) -> int:
    """Replay the bag; exit code 0, or 1 with a one-line message on stderr."""
    if args.rate is not None and args.rate <= 0:
        print(f'blimp replay: --rate must be positive, got {args.rate}', file=sys.stderr)
        return 1
    try:
        bag = open_bag(args.bag)
    except BagError as exc:
        print(f'blimp replay: {exc}', file=sys.stderr)
        return 1
    if bag.recovery:
        print(f'blimp replay: {bag.recovery}', file=sys.stderr)
    import rclpy
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    rclpy.init()
    try:
        node = Node('blimp_replay', namespace=args.namespace or '')
    except InvalidNamespaceException as exc:
        rclpy.try_shutdown()
        print(f'blimp replay: --namespace: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 1
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        player = BagPlayer(node, bag, topics=args.topics, clock=not args.no_clock, rate=args.rate,
                           spin=lambda: spin_until_idle(executor), ack_timeout=0.0,
                           settle=args.settle, relative=args.namespace is not None)
        missing = player.wait_for_subscribers(args.wait_subscribers)
        if missing:
            node.get_logger().warning(f'no subscriber yet on {", ".join(missing)}; publishing anyway')
        count = player.play()
    except BagError as exc:
        print(f'blimp replay: {exc}', file=sys.stderr)
        return 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    span = '' if player.last_time_ns is None else \
        f' ({bag.start_ns * 1e-9:.3f} to {player.last_time_ns * 1e-9:.3f} s)'
    print(f'replayed {count} messages{span} from {bag.path}', file=sys.stderr)
    return 0
