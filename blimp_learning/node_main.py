"""The one ``main()`` body every entry point of the suite shares (sim node included)."""
import signal
import sys
from contextlib import contextmanager
from typing import Callable, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

STOP_POLL_S = 0.1   # how often the spin loop looks for a stop request [wall s]


@contextmanager
def stop_requests():
    """Within: SIGINT and SIGTERM append to the yielded list instead of raising.

    A stop then ends the spin loop between callbacks. Python's KeyboardInterrupt lands wherever
    the main thread is; inside rclpy's ``Future.__init__`` it printed an "Exception ignored"
    traceback. Pair with ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``.
    """
    stop = []
    previous = {s: signal.signal(s, lambda signum, frame: stop.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextmanager
def ros_session(args=None):
    """Initialise rclpy with the stop handling above; yields (stop requests, executor).

    Leaving it shuts the executor down, destroys every node added to it and shuts rclpy down.
    """
    with stop_requests() as stop:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor()
        try:
            yield stop, executor
        finally:
            nodes = executor.get_nodes()
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()


def run_node(node_factory: Callable, args=None, prog: str = '',
             config_errors: Tuple[Type[Exception], ...] = (ValueError,)) -> int:
    """Create the node and spin it until SIGINT or SIGTERM; a bad parameter exits 1 quietly."""
    with ros_session(args) as (stop, executor):
        try:
            node = node_factory()
        except config_errors as exc:
            print(f'{prog}: {exc}', file=sys.stderr)
            return 1
        executor.add_node(node)
        try:
            while not stop and rclpy.ok():
                executor.spin_once(timeout_sec=STOP_POLL_S)
        except ExternalShutdownException:
            pass
        finally:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
    return 0
