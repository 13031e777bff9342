"""The one ``main()`` body every entry point of the suite shares (sim node included)."""
import sys
from typing import Callable, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy


def run_node(node_factory: Callable, args=None, prog: str = '',
             config_errors: Tuple[Type[Exception], ...] = (ValueError,)) -> int:
    """Create the node and spin it until Ctrl-C or SIGTERM; a bad parameter exits 1 quietly.

    rclpy 7.1.6 (these wheels) returns None from ``init()``, so no ``with rclpy.init():``.
    """
    rclpy.init(args=args)
    try:
        try:
            node = node_factory()
        except config_errors as exc:
            print(f'{prog}: {exc}', file=sys.stderr)
            return 1
        try:
            rclpy.spin(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except _rclpy.RCLError:
            # SIGTERM can shut the context down between two waits: a clean exit too.
            if rclpy.ok():
                raise
        finally:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0
