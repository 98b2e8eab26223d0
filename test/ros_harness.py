"""In-process ROS 2 test harness: one rclpy.Context per test, bounded spinning, teardown."""

import time
from typing import Callable, Dict, List, Optional

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter


class Harness:
    """Nodes in one context and domain, spun by one executor with deadlines."""

    def __init__(self, domain_id: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.domain_id = domain_id
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: List = []

    def add(self, cls, params: Optional[Dict] = None, namespace: Optional[str] = None,
            name: Optional[str] = None):
        overrides = [Parameter(k, value=v) for k, v in (params or {}).items()]
        kwargs = {'context': self.context, 'parameter_overrides': overrides}
        if namespace:
            kwargs['namespace'] = namespace
        node = cls(name, **kwargs) if name else cls(**kwargs)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def node(self, name: str):
        n = rclpy.create_node(name, context=self.context)
        self.executor.add_node(n)
        self.nodes.append(n)
        return n

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until predicate() is true or ``timeout`` seconds of wall time pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def call(self, client, request, timeout: float = 5.0):
        assert client.wait_for_service(timeout_sec=timeout), 'service not available'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), 'service call timed out'
        return future.result()

    def close(self) -> None:
        for n in reversed(self.nodes):
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
