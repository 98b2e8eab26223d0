"""The process around a node: the Jazzy main() with a safe stop before shutdown."""

import signal
import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt


def run(node_factory: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """The Jazzy main(): init, spin, command a safe state, destroy, try_shutdown.

    rclpy's own signal handlers would shut the context down before ``finally`` runs, and a
    node could then no longer send its safe state; so SIGINT and SIGTERM raise
    KeyboardInterrupt here and the node's ``safe_stop()`` runs while the context is alive.
    Returns the exit code: 0 on a normal or Ctrl-C exit, 2 when the node refused its
    parameters at start-up (the reason is printed).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        node = node_factory()
    except ValueError as err:
        print(f'[FATAL] invalid parameters: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        safe_stop = getattr(node, 'safe_stop', None)
        if safe_stop is not None:
            safe_stop()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
