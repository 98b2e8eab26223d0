"""Shared ROS 2 plumbing for the uwmanip nodes: parameters, diagnostics, counters, main().

Only nodes import this module; the control core stays free of rclpy.
"""

from dataclasses import dataclass
import math
import signal
import statistics
import sys
import time
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

# Every topic of the project: reliable, volatile, keep last 10 (ros2_control's defaults).
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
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
            out['p99'] = xs[min(len(xs) - 1, int(0.99 * len(xs)))]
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


LEVEL = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
         'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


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
