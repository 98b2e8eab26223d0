"""In-process ROS 2 test harness: one rclpy.Context per test, bounded spinning, teardown."""

import sys
import time
from typing import Callable, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.ros import process
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS


class Harness:
    """Nodes in one context and domain, spun by one executor with deadlines."""

    def __init__(self, domain_id: int) -> None:
        # The harness is the process of the nodes it composes: it sets the GIL switch
        # interval as process.run() does for the hot nodes, and restores it at close.
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(process.HOT_SWITCH_INTERVAL)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.domain_id = domain_id
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: List = []

    def add(self, cls, params: Optional[Dict] = None, namespace: Optional[str] = None,
            name: Optional[str] = None, remap: Optional[Dict[str, str]] = None):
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
        sys.setswitchinterval(self._switch_interval)


def set_params(h, client, params):
    assert client.wait_for_services(timeout_sec=5.0)
    future = client.set_parameters(params)
    assert h.spin_until(future.done, 5.0)
    return future.result().results


class FakeArm:
    """Publishes JointStates and a reference, records commands."""

    def __init__(self, h, q=(0.3, 0.2), qd=(0.0, 0.0)):
        self.h = h
        self.node = h.node('fake_arm')
        self.pub = self.node.create_publisher(JointState, 'joint_states', QOS)
        self.ref_pub = self.node.create_publisher(JointTrajectory, 'reference', REFERENCE_QOS)
        self.commands = []
        self.node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                      lambda m: self.commands.append(list(m.data)), QOS)
        self.q, self.qd = list(q), list(qd)
        self.t = 1.0

    def reference(self, p, v=(0.0, 0.0), a=(0.0, 0.0), names=('joint1', 'joint2')):
        msg = JointTrajectory(joint_names=list(names), points=[JointTrajectoryPoint(
            positions=list(p), velocities=list(v), accelerations=list(a))])
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(self.t), 0
        self.ref_pub.publish(msg)

    def state(self, dt=0.001, effort=(), names=('joint1', 'joint2'), q=None, qd=None,
              stamp=None):
        self.t += dt
        t = self.t if stamp is None else stamp
        msg = JointState(name=list(names), position=list(self.q if q is None else q),
                         velocity=list(self.qd if qd is None else qd), effort=list(effort))
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
        self.pub.publish(msg)

    def exchange(self, **kw):
        """Publish one JointState and wait for the command it causes."""
        n = len(self.commands)
        self.state(**kw)
        assert self.h.spin_until(lambda: len(self.commands) > n, 5.0), 'no command'
        return self.commands[-1]


def connect(h, arm, ctrl):
    assert h.spin_until(lambda: ctrl.count_publishers('joint_states') >= 1
                        and arm.node.count_subscribers('effort_controller/commands') >= 1, 5.0)


class DiagRecorder:
    """Keeps the latest DiagnosticStatus of every name seen on /diagnostics."""

    def __init__(self, node):
        self.last = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', self._cb, QOS)

    def _cb(self, msg):
        for st in msg.status:
            self.last[st.name] = st

    def find(self, suffix):
        """Return the latest status whose name ends with ``suffix``, or None."""
        for name, st in self.last.items():
            if name.endswith(suffix):
                return st
        return None

    def values(self, suffix):
        """(status, {key: value}) of ``find(suffix)``; (None, {}) if none yet."""
        st = self.find(suffix)
        return (st, {kv.key: kv.value for kv in st.values}) if st else (None, {})
