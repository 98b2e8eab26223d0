"""Shared ROS 2 plumbing for the uwmanip nodes: parameters, diagnostics, counters, main().

Only nodes import this module; the control core stays free of rclpy.
"""

import contextlib
from dataclasses import dataclass
import math
import os
import signal
import statistics
import sys
import threading
import time
import traceback
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from uwmanip_control.metrics import percentile

# Every topic of the project: reliable, volatile, keep last 100 (100 ms at 1 kHz).
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
# The reference is latched (transient local, last 1): a controller that starts late, or
# restarts, gets the current reference point at once.  History lives in the publisher, so a
# dead trajectory node leaves nothing stale behind.
REFERENCE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Parameters every rclpy node has, accepted in a params file.
STANDARD_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


@dataclass(frozen=True)
class ParamSpec:
    """A declared parameter: default, meaning, units and range (for the descriptor)."""

    name: str
    default: Any
    description: str
    units: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    scalar_or_array: bool = False  # a double for all joints or a per-joint double array

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.units:
            text += f' [{self.units}]'
        d = ParameterDescriptor(name=self.name, description=text, read_only=self.read_only)
        if self.scalar_or_array:
            d.dynamic_typing = True
            d.additional_constraints = 'a double for every joint, or a list with one per joint'
        elif isinstance(self.default, bool):
            pass
        elif isinstance(self.default, int) and self.low is not None:
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high),
                                            step=1)]
        elif isinstance(self.default, float) and self.low is not None and \
                math.isfinite(self.low) and self.high is not None and math.isfinite(self.high):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                         to_value=float(self.high), step=0.0)]
        return d


def declare(node: Node, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on the node, then refuse overrides that name no parameter."""
    specs = list(specs)
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    known = {s.name for s in specs} | STANDARD_PARAMETERS
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    unknown = sorted(n for n in overrides if n not in known and not n.startswith('qos_overrides.'))
    if unknown:
        raise ValueError(f'unknown parameter(s) {", ".join(unknown)} for node '
                         f'{node.get_name()}; known: {", ".join(sorted(known))}')


def value(param: Parameter) -> Any:
    """A parameter's value as plain Python (arrays as lists)."""
    v = param.value
    if isinstance(v, (list, tuple)) or type(v).__name__ == 'array':
        return list(v)
    return v


def current_values(node: Node, names: Iterable[str]) -> Dict[str, Any]:
    return {n: value(node.get_parameter(n)) for n in names}


def install_parameter_handlers(node: Node, names: Sequence[str],
                               check: Callable[[Dict[str, Any]], Any],
                               apply: Callable[[Dict[str, Any]], None]) -> None:
    """Validate every change as a whole (``check`` raises ValueError), then ``apply`` it.

    ``check`` receives the node's current values with the proposed ones merged in, so a
    rule that spans two parameters sees the other's current value even when ``ros2 param
    set`` changes one at a time.  A rejection returns one SetParametersResult whose reason
    names the parameter, the value and the rule; the running core never sees it.
    """
    watched = set(names)

    def on_set(params: List[Parameter]) -> SetParametersResult:
        mine = [p for p in params if p.name in watched]
        if not mine:
            return SetParametersResult(successful=True)
        merged = current_values(node, names)
        for p in mine:
            merged[p.name] = value(p)
        try:
            check(merged)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def post_set(params: List[Parameter]) -> None:
        if any(p.name in watched for p in params):
            apply(current_values(node, names))

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)


class RejectCounter:
    """Counts rejected inputs by reason and logs each reason at most every ``period`` s."""

    def __init__(self, node: Node, period: float = 2.0) -> None:
        self._node = node
        self._period = period
        self.counts: Dict[str, int] = {}
        self._last_log: Dict[str, float] = {}

    def reject(self, reason: str, detail: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        now = time.monotonic()
        if now - self._last_log.get(reason, -math.inf) >= self._period:
            self._last_log[reason] = now
            self._node.get_logger().warning(
                f'rejected message ({reason}, {self.counts[reason]} so far): {detail}')

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class WindowStats:
    """Samples over the last diagnostics period: rate and latency summaries."""

    def __init__(self) -> None:
        self.samples: List[float] = []
        self.events = 0
        self._t0 = time.monotonic()

    def add(self, x: Optional[float] = None) -> None:
        self.events += 1
        if x is not None:
            self.samples.append(x)

    def roll(self) -> Dict[str, float]:
        now = time.monotonic()
        span = max(now - self._t0, 1e-9)
        xs = sorted(self.samples)
        out = {'rate_hz': self.events / span}
        if xs:
            out['median'] = statistics.median(xs)
            out['p99'] = percentile(xs, 99.0)
            out['max'] = xs[-1]
        self.samples = []
        self.events = 0
        self._t0 = now
        return out


def status(name: str, hardware_id: str, level: bytes, message: str,
           values: Dict[str, Any]) -> DiagnosticStatus:
    """A DiagnosticStatus with its key/values formatted as strings."""
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f'{v:.6g}'
        return str(v)
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=fmt(v)) for k, v in values.items()])


def publish_status(node: Node, publisher, what: str, hardware_id: str, level: str,
                   message: str, values: Dict[str, Any]) -> None:
    """One DiagnosticArray with the status '<node fqn>: <what>' at level ok|warn|error."""
    arr = DiagnosticArray()
    arr.header.stamp = node.get_clock().now().to_msg()
    arr.status = [status(f'{node.get_fully_qualified_name()}: {what}', hardware_id,
                         LEVEL[level], message, values)]
    publisher.publish(arr)


LEVEL = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
         'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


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
        self.node = Node(f'{owner.get_name()}_{suffix}', namespace=owner.get_namespace(),
                         context=owner.context, start_parameter_services=False,
                         enable_rosout=False)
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
            self._wake.trigger()
            self._thread.join(timeout=2.0)
            self._thread = None
        self._wake.destroy()
        self.node.destroy_node()


def raise_thread_priority(node: Node, priority: int, what: str) -> bool:
    """Put the calling thread on SCHED_FIFO at ``priority`` (0 = leave it alone).

    Needs CAP_SYS_NICE or an rtprio limit (as ros2_control's control thread does); without
    them it warns and the thread keeps normal scheduling.
    """
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as err:
        node.get_logger().warning(f'cannot use SCHED_FIFO priority {priority} for {what} '
                                  f'({err}); it runs at normal priority')
        return False
    node.get_logger().info(f'{what} at SCHED_FIFO priority {priority}')
    return True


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
