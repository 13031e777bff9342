"""The one ``main()`` body every entry point of the suite shares (sim node included)."""
import re
import signal
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, List, Tuple, Type

import rclpy
import rclpy.logging
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions

from blimp_learning.params import nodes
from blimp_learning.params.check import check_file, unknown_parameter
from blimp_learning.params.params_file import ParamsFileError, ros_args_readable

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

    A params file is read as ``params_file`` reads it (ints and floats may mix in a list);
    one rcl still refuses is a ParamsFileError with rcl's reason.

    Leaving it shuts the executor down, destroys every node added to it and shuts rclpy down.
    """
    argv = ros_args_readable(sys.argv if args is None else args)
    with stop_requests() as stop:
        try:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.RCLError as exc:   # e.g. a params file rcl cannot parse
            # rcl appends ", at /path/file.c:123" per frame: the user needs the first reason only.
            raise ParamsFileError(re.sub(r',? at /\S+:\d+', '', str(exc))) from None
        executor = SingleThreadedExecutor()
        try:
            yield stop, executor
        finally:
            nodes = executor.get_nodes()
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()


def drain(executor, limit: int = 100000) -> None:
    """Run the callbacks of messages DDS already delivered, then return."""
    for _ in range(limit):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ExternalShutdownException):
            return
        handler()


def checked_arguments(argv: List[str], node: str) -> List[str]:
    """Check the parameters of a node's ROS arguments against its declaration; return the warnings.

    Each ``--params-file`` (``params.nodes.check``) and each ``-p name:=value`` (rclpy ignores a
    name the node never declared). A ``-r __node:=name`` remap is the same node under that name.
    ParamsFileError names the file or argument and the parameter.
    """
    args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    pairs = list(zip(args, args[1:], strict=False))
    name = next((v.split(':=', 1)[1] for k, v in pairs if k in ('-r', '--remap')
                 and v.split(':=', 1)[0] in ('__node', '__name') and ':=' in v), node)
    declared = nodes.declared if name == node else (
        lambda n: nodes.declared(node if n == name else n))
    suite = (*nodes.NODES, name) if name not in nodes.NODES else tuple(nodes.NODES)
    warnings = []
    for flag, value in pairs:
        if flag == '--params-file' and Path(value).is_file():
            warnings += check_file(value, name, declared, suite, namespaced=True)
        elif flag in ('-p', '--param') and ':=' in value:
            why = unknown_parameter(value.split(':=', 1)[0], *declared(node), node)
            if why:
                raise ParamsFileError(f'{flag} {value}: {why}')
    return warnings


def run_node(node_factory: Callable, args=None, prog: str = '',
             config_errors: Tuple[Type[Exception], ...] = (ValueError,)) -> int:
    """Create the node and spin it until SIGINT or SIGTERM; a bad parameter exits 1 with one line.

    ``prog`` is the node's name: its params files are checked against what it declares before
    rclpy reads them (``checked_arguments``), their warnings logged on its logger. On a stop, a
    node with ``drain_on_stop`` first handles what DDS already delivered; then every node's
    ``close()`` runs.
    """
    argv = sys.argv if args is None else args
    try:
        warnings = checked_arguments(argv, prog) if prog in nodes.NODES else []
        with ros_session(argv) as (stop, executor):
            for message in warnings:
                rclpy.logging.get_logger(prog).warning(message)
            return _spin(node_factory, stop, executor, prog, config_errors)
    except ParamsFileError as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return 1


def _spin(node_factory: Callable, stop, executor, prog: str, config_errors) -> int:
    try:
        node = node_factory()
    except config_errors as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return 1
    executor.add_node(node)
    try:
        # A node that cannot go on (the sim's state went non-finite, a bag write failed) sets
        # ``failed``: exit 1.
        while not stop and rclpy.ok() and not getattr(node, 'failed', False):
            executor.spin_once(timeout_sec=STOP_POLL_S)
        if getattr(node, 'drain_on_stop', False) and not getattr(node, 'failed', False):
            drain(executor)
    except ExternalShutdownException:
        pass
    finally:
        close = getattr(node, 'close', None)
        if close is not None:
            close()
    return 1 if getattr(node, 'failed', False) else 0
