"""Hot-path subscriptions served outside the node's executor (1 kHz topics).

rclpy's executor walks every entity of a node (parameter services, timers, QoS event
handlers ...) and wraps each callback in a task on every wake-up: a few hundred microseconds
per message.  Hot-path subscriptions live on a helper node ``<name>_io`` (no parameter
services, no rosout) served by a thread of its own, in one of three ways (``BACKEND``,
or the environment variable ``UWMANIP_HOT_PATH``):

* ``waitset`` (the default): the thread blocks on an rclpy wait set that holds only these
  subscriptions and a stop guard condition, and takes each message itself.  It uses
  rclpy's implementation-level API (``rclpy.impl``), so it runs only on a checked rclpy
  (7.x, Jazzy) and refuses others with a clear error naming the public alternative.
* ``executor``: a SingleThreadedExecutor of its own spins the helper node (public API).
* ``events``: rclpy.experimental.EventsExecutor spins the helper node (public API,
  experimental in Jazzy).

With ``spin=False`` no thread is started and the caller's own loop calls ``take``.
"""

import contextlib
import enum
import importlib.metadata
import os
import threading
import traceback
from typing import Callable, List, Optional, Sequence
import xml.etree.ElementTree as ET

from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.node import Node

SUPPORTED_RCLPY_MAJOR = 7  # Jazzy: the waitset backend is checked against this API
POLL_S = 0.1  # [s] the executor backends look at the stop flag at least this often


class Backend(str, enum.Enum):
    WAITSET = 'waitset'
    EXECUTOR = 'executor'
    EVENTS = 'events'


# The wait set is the default: beside it on this machine the public executor kept the
# controller's receipt-to-publish p99 within 20 % but cut lockstep throughput by 25-55 %
# (doc/development.md, benchmarks).  The public backends are one environment variable away.
DEFAULT = Backend.WAITSET


def rclpy_version() -> Optional[str]:
    """Return the installed rclpy version (wheel metadata, else its package.xml), or None."""
    for dist in ('ros-rclpy', 'rclpy'):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('rclpy'), 'package.xml')
        return ET.parse(path).getroot().findtext('version')
    except (ImportError, LookupError, OSError, ET.ParseError, ValueError, KeyError):
        return None


def backend() -> Backend:
    """Return the configured backend; ValueError naming the choices for a bad value."""
    value = os.environ.get('UWMANIP_HOT_PATH', DEFAULT.value)
    try:
        return Backend(value)
    except ValueError:
        raise ValueError(f'UWMANIP_HOT_PATH={value!r} is invalid: must be one of '
                         f'{", ".join(b.value for b in Backend)}') from None


def waitset_api():
    """Return rclpy's implementation module after checking the rclpy version."""
    version = rclpy_version()
    major = version.split('.')[0] if version else None
    if major != str(SUPPORTED_RCLPY_MAJOR):
        raise RuntimeError(
            f'the waitset hot path is checked against rclpy {SUPPORTED_RCLPY_MAJOR}.x (Jazzy), '
            f'found {version or "an unknown version"}; run with UWMANIP_HOT_PATH=executor '
            '(public API) instead')
    from rclpy.impl.implementation_singleton import rclpy_implementation
    return rclpy_implementation


class HotPath:
    """Time-critical subscriptions on a helper node, served by a thread of their own.

    Topic names are resolved with the owner's remapping rules, so ``-r`` arguments apply.
    ``topics``: (msg_type, topic, callback, qos, raw) tuples, or with a sixth element True
    for a callback that takes the message's info too, ``callback(msg, info)`` (rclpy's dict:
    ``publication_sequence_number``, the timestamps).  A callback that raises is reported
    (``error``, a FATAL log) and shuts the context down, as ``rclpy.spin`` would.
    """

    def __init__(self, owner: Node, topics: Sequence[tuple], spin: bool = True,
                 suffix: str = 'io', mode: Optional[Backend] = None) -> None:
        self.mode = Backend(mode) if mode is not None else backend()
        self._impl = waitset_api() if self.mode is Backend.WAITSET else None
        # The helper takes no process-wide arguments: a `-r __node:=NAME` meant for the
        # owner must not rename it too (its name and namespace come from the owner, and the
        # owner resolves the topics with its own remapping rules).
        self.node = Node(f'{owner.get_name()}_{suffix}', namespace=owner.get_namespace(),
                         context=owner.context, start_parameter_services=False,
                         enable_rosout=False, use_global_arguments=False)
        self._subs: List[tuple] = []
        self.delivered = 0
        for msg_type, topic, callback, qos, raw, *info in topics:
            with_info = bool(info and info[0])
            counted = self._counted(callback, with_info)
            sub = self.node.create_subscription(msg_type, owner.resolve_topic_name(topic),
                                                counted, qos, raw=raw)
            self._subs.append((sub, msg_type, raw, counted, with_info))
        self._stop = threading.Event()
        self._logger = owner.get_logger()
        self.error: Optional[str] = None
        self._wake = GuardCondition(None, None, context=owner.context)
        self._executor: Optional[Executor] = None
        if self.mode is Backend.EXECUTOR:
            self._executor = SingleThreadedExecutor(context=owner.context)
        elif self.mode is Backend.EVENTS:
            from rclpy.experimental import EventsExecutor
            self._executor = EventsExecutor(context=owner.context)
        if self._executor is not None:
            self._executor.add_node(self.node)
        self._thread: Optional[threading.Thread] = None
        if spin:
            self._thread = threading.Thread(target=self._serve, daemon=True,
                                            name=self.node.get_name())
            self._thread.start()

    def _counted(self, callback: Callable, with_info: bool) -> Callable:
        # With two parameters rclpy hands over the message's info as well; the events
        # executor (experimental) calls with the message alone, so the info is then empty.
        if not with_info:
            def deliver(msg) -> None:
                self.delivered += 1
                callback(msg)
            return deliver

        def deliver_with_info(msg, info=None) -> None:
            self.delivered += 1
            callback(msg, info or {})
        return deliver_with_info

    # ------------------------------------------------------------------ serving
    def _serve(self) -> None:
        context = self.node.context
        try:
            if self.mode is Backend.WAITSET:
                self._serve_waitset()
            else:
                while not self._stop.is_set() and context.ok():
                    self._executor.spin_once(timeout_sec=POLL_S)
        except Exception:  # noqa: B902 - a callback bug must not leave a silent node
            if self._stop.is_set() or not context.ok():
                return
            # As rclpy.spin would propagate it: say what failed, then shut the context
            # down so the process stops (the servos hold on their own timeout).
            self.error = traceback.format_exc()
            self._logger.fatal(f'hot-path callback failed, shutting down:\n{self.error}')
            context.try_shutdown()

    def _serve_waitset(self) -> None:
        context = self.node.context
        wait_set = self._impl.WaitSet(len(self._subs), 1, 0, 0, 0, 0, context.handle)
        while not self._stop.is_set() and context.ok():
            wait_set.clear_entities()
            with contextlib.ExitStack() as stack:
                for sub, *_ in self._subs:
                    stack.enter_context(sub.handle)
                    wait_set.add_subscription(sub.handle)
                stack.enter_context(self._wake.handle)
                wait_set.add_guard_condition(self._wake.handle)
                wait_set.wait(int(POLL_S * 1e9))  # [ns]; the stop guard wakes it at once
            if self._stop.is_set():
                return
            self.take()

    def take(self) -> None:
        """Deliver every message waiting now to its callback."""
        if self._executor is not None:
            while True:
                before = self.delivered
                self._executor.spin_once(timeout_sec=0.0)
                if self.delivered == before:
                    return
        for sub, msg_type, raw, callback, with_info in self._subs:
            with sub.handle:
                while True:
                    taken = sub.handle.take_message(msg_type, raw)
                    if taken is None:
                        break
                    if with_info:
                        callback(*taken)
                    else:
                        callback(taken[0])

    # ------------------------------------------------------------------ state
    @property
    def alive(self) -> bool:
        """True while the serving thread runs (False with ``spin=False``)."""
        return self._thread is not None and self._thread.is_alive()

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for the serving thread to end; True when it has."""
        if self._thread is not None:
            self._thread.join(timeout=timeout)
        return not self.alive

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            if self._thread.is_alive():
                self._wake.trigger()
                self._thread.join(timeout=2.0)
            self._thread = None
        if self._executor is not None:
            self._executor.remove_node(self.node)
            self._executor.shutdown(timeout_sec=1.0)
            self._executor = None
        self._wake.destroy()
        self.node.destroy_node()
