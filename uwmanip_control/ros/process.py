"""The process around a node: the Jazzy main() with a safe stop before shutdown."""

import signal
import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

# Python's GIL switch interval for processes with hot threads [s]: a reader or 1 kHz thread
# gets the GIL back within this, not after the default 5 ms.
HOT_SWITCH_INTERVAL = 0.0001
STOP_POLL = 0.1  # [s] the spin loop looks at the stop flag at least this often


class _StopFlag:
    """Set by SIGINT / SIGTERM; the handler only records the signal, it never raises."""

    def __init__(self) -> None:
        self.signum: Optional[int] = None

    def __call__(self, signum, frame) -> None:
        self.signum = signum


def run(node_factory: Callable[[], Node], args: Optional[List[str]] = None,
        switch_interval: Optional[float] = None) -> int:
    """Run a node as the Jazzy main(): init, spin, safe state, destroy, try_shutdown.

    rclpy's own signal handlers would shut the context down before ``finally`` runs, and a
    node could then no longer send its safe state.  Here SIGINT and SIGTERM only set a flag
    (raising from a handler could land inside rclpy's C++ code and end in a traceback); the
    spin loop sees it within ``STOP_POLL``, and the node's ``safe_stop()`` runs while the
    context is alive.  ``switch_interval`` [s] sets ``sys.setswitchinterval`` for the
    process.  Returns the exit code: 0 on a signalled exit, 1 when the node shut its context
    down after a failure, 2 when the node refused its parameters at start-up (one line on
    stderr, no traceback).
    """
    stop = _StopFlag()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if switch_interval is not None:
        sys.setswitchinterval(switch_interval)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = node_factory()
    except ValueError as err:
        print(f'[FATAL] invalid parameters: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        while stop.signum is None and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_POLL)
        if stop.signum is None:
            # The context went down from inside: a worker thread failed and said why.
            print('[FATAL] the node shut down after a failure (see the log above)',
                  file=sys.stderr)
            code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        safe_stop = getattr(node, 'safe_stop', None)
        if safe_stop is not None:
            safe_stop()
        executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code
