"""Hot-path subscriptions served outside the node's executor (1 kHz topics)."""

import contextlib
import threading
import traceback
from typing import Optional, Sequence

from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node


class HotPath:
    """Time-critical subscriptions, served outside the node's own executor.

    rclpy's executor walks every entity of a node (parameter services, timers, QoS event
    handlers ...) and wraps each callback in a task on every wake-up: a few hundred
    microseconds per message.  Hot-path subscriptions live on an internal node
    ``<name>_io`` (no parameter services, no rosout) and one thread blocks on a wait set that
    holds only them and a stop guard condition, taking each message and calling its
    callback directly.  With ``spin=False`` no thread is started and the caller's own loop
    polls ``take``.  Topic names are resolved with the owner's remapping rules, so ``-r``
    arguments apply.  ``topics``: (msg_type, topic, callback, qos, raw) tuples.
    """

    def __init__(self, owner: Node, topics: Sequence[tuple], spin: bool = True,
                 suffix: str = 'io') -> None:
        # The helper takes no process-wide arguments: a `-r __node:=NAME` meant for the
        # owner must not rename it too (its name and namespace come from the owner, and the
        # owner resolves the topics with its own remapping rules).
        self.node = Node(f'{owner.get_name()}_{suffix}', namespace=owner.get_namespace(),
                         context=owner.context, start_parameter_services=False,
                         enable_rosout=False, use_global_arguments=False)
        self._subs = []
        for msg_type, topic, callback, qos, raw in topics:
            sub = self.node.create_subscription(msg_type, owner.resolve_topic_name(topic),
                                                callback, qos, raw=raw)
            self._subs.append((sub, msg_type, raw, callback))
        self._stop = threading.Event()
        self._logger = owner.get_logger()
        self.error: Optional[str] = None
        self._wake = GuardCondition(None, None, context=owner.context)
        self._thread: Optional[threading.Thread] = None
        if spin:
            self._thread = threading.Thread(target=self._spin, daemon=True,
                                            name=self.node.get_name())
            self._thread.start()

    def _spin(self) -> None:
        context = self.node.context
        wait_set = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, context.handle)
        while not self._stop.is_set() and context.ok():
            wait_set.clear_entities()
            with contextlib.ExitStack() as stack:
                for sub, _, _, _ in self._subs:
                    stack.enter_context(sub.handle)
                    wait_set.add_subscription(sub.handle)
                stack.enter_context(self._wake.handle)
                wait_set.add_guard_condition(self._wake.handle)
                wait_set.wait(100_000_000)  # [ns]; the stop guard wakes it at once
            if self._stop.is_set():
                return
            try:
                self.take()
            except Exception:  # noqa: B902 - a callback bug must not leave a silent node
                # As rclpy.spin would propagate it: say what failed, then shut the context
                # down so the process stops (the servos hold on their own timeout).
                self.error = traceback.format_exc()
                self._logger.fatal(f'hot-path callback failed, shutting down:\n{self.error}')
                context.try_shutdown()
                return

    @property
    def alive(self) -> bool:
        """True while the serving thread runs (False with ``spin=False``)."""
        return self._thread is not None and self._thread.is_alive()

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for the serving thread to end; True when it has."""
        if self._thread is not None:
            self._thread.join(timeout=timeout)
        return not self.alive

    def take(self) -> None:
        """Deliver every message waiting now to its callback."""
        for sub, msg_type, raw, callback in self._subs:
            with sub.handle:
                while True:
                    taken = sub.handle.take_message(msg_type, raw)
                    if taken is None:
                        break
                    callback(taken[0])

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            if self._thread.is_alive():
                self._wake.trigger()
                self._thread.join(timeout=2.0)
            self._thread = None
        self._wake.destroy()
        self.node.destroy_node()
