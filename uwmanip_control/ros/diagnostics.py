"""Diagnostics helpers: rejection counters, windowed statistics, DiagnosticStatus."""

import statistics
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from uwmanip_control.core.metrics import percentile


def log(logger, level: str, text: str) -> None:
    """Log ``text`` at ``level`` (info | warn | error) from the pure layers' log lines.

    rclpy ties a severity to each call site, so every level has its own call here.
    """
    if level == 'error':
        logger.error(text)
    elif level == 'warn':
        logger.warning(text)
    else:
        logger.info(text)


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
    """Make a DiagnosticStatus with its key/values formatted as strings."""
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
