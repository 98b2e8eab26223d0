"""One public helper for driving ROS 2 from Python.

A private context with an executor and bounded spinning, a diagnostics reader, and
spawning / stopping executables.

The test harness (``test/ros_harness.py``) and the ROS benchmarks (``study/ros_bench.py``,
``study/link_bench.py``) are built on it.  Nothing here spins without a deadline.
"""

import os
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from uwmanip_control.ros.qos import QOS


class Session:
    """Nodes in one rclpy.Context (and domain), spun by one executor with deadlines.

    ``switch_interval`` [s]: set ``sys.setswitchinterval`` while the session lives (the
    session is the process of the nodes it composes, as ``process.run`` is for one node).
    """

    def __init__(self, domain_id: Optional[int] = None,
                 switch_interval: Optional[float] = None) -> None:
        self._switch_interval = sys.getswitchinterval()
        if switch_interval is not None:
            sys.setswitchinterval(switch_interval)
        self.context = rclpy.Context()
        if domain_id is None:
            rclpy.init(context=self.context)
        else:
            rclpy.init(context=self.context, domain_id=domain_id)
        self.domain_id = domain_id
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: List[Node] = []

    def add(self, cls, params: Optional[Dict] = None, namespace: Optional[str] = None,
            name: Optional[str] = None, remap: Optional[Dict[str, str]] = None):
        """Construct a node class in this context with parameter overrides and remaps."""
        overrides = [Parameter(k, value=v) for k, v in (params or {}).items()]
        kwargs = {'context': self.context, 'parameter_overrides': overrides}
        if remap:
            args = ['--ros-args']
            for src, dst in remap.items():
                args += ['-r', f'{src}:={dst}']
            kwargs['cli_args'] = args
        if namespace:
            kwargs['namespace'] = namespace
        node = cls(name, **kwargs) if name else cls(**kwargs)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def node(self, name: str) -> Node:
        """Create a plain node in this context, spun with the others."""
        n = rclpy.create_node(name, context=self.context)
        self.executor.add_node(n)
        self.nodes.append(n)
        return n

    def remove(self, node: Node) -> None:
        """Take a node out and destroy it (as its process ending would)."""
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

    def spin_until(self, predicate: Callable[[], bool], timeout: float,
                   step: float = 0.01) -> bool:
        """Spin until predicate() is true or ``timeout`` seconds of wall time pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def call(self, client, request, timeout: float = 5.0):
        """Call a service and wait for the answer; RuntimeError when none comes in time."""
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f'service {client.srv_name} not available')
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout):
            raise RuntimeError(f'service {client.srv_name} timed out')
        return future.result()

    def close(self) -> None:
        """Destroy every node, shut the context down, restore the switch interval."""
        for n in reversed(self.nodes):
            self.executor.remove_node(n)
            n.destroy_node()
        self.nodes = []
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        sys.setswitchinterval(self._switch_interval)


class DiagnosticsReader:
    """Keeps the latest DiagnosticStatus of every name seen on /diagnostics."""

    def __init__(self, node: Node) -> None:
        self.last: Dict[str, DiagnosticStatus] = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_array, QOS)

    def _on_array(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.last[st.name] = st

    def find(self, suffix: str) -> Optional[DiagnosticStatus]:
        """Return the latest status whose name ends with ``suffix``, or None."""
        for name, st in self.last.items():
            if name.endswith(suffix):
                return st
        return None

    def values(self, suffix: str) -> Tuple[Optional[DiagnosticStatus], Dict[str, str]]:
        """Return (status, {key: value}) of ``find(suffix)``; (None, {}) if none yet."""
        st = self.find(suffix)
        return (st, {kv.key: kv.value for kv in st.values}) if st else (None, {})

    def value(self, suffix: str, key: str) -> Optional[float]:
        """Return one numeric value of the status ending with ``suffix``, or None."""
        _, values = self.values(suffix)
        return float(values[key]) if key in values else None


def spawn(args: Sequence[str], env: Optional[Dict[str, str]] = None,
          quiet: bool = True) -> subprocess.Popen:
    """Start an executable (output discarded when ``quiet``)."""
    out = subprocess.DEVNULL if quiet else None
    return subprocess.Popen(list(args), stdout=out, stderr=out,
                            env=dict(os.environ) if env is None else env)


def stop(procs: Sequence[subprocess.Popen], timeout: float = 10.0) -> List[int]:
    """SIGINT every process still running, wait ``timeout`` each, kill stragglers."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            p.kill()
            codes.append(p.wait())
    return codes
