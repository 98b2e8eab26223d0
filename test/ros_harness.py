"""In-process ROS 2 test harness: one rclpy.Context per test, bounded spinning, teardown."""

import ctypes
import glob
import os
import signal
import subprocess
import threading
import time
from typing import List, Optional

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.ros import process
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
from uwmanip_control.ros.servo_modes import announce_ready_arm
from uwmanip_control.ros.session import DiagnosticsReader, Session


# The waypoint trajectory the lockstep and the serial-chain tests send:
# (time_from_start [s], (joint1, joint2) [rad]), at most about 0.3 rad/s.
FIVE_WAYPOINTS = [(2.0, (0.3, 0.2)), (4.0, (0.6, 0.5)), (6.0, (0.4, 0.8)), (8.0, (0.1, 0.4)),
                  (10.0, (0.0, 0.2))]


class Harness(Session):
    """A Session in its own domain with the hot-path switch interval, as the tests use it."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, switch_interval=process.HOT_SWITCH_INTERVAL)

    def call(self, client, request, timeout: float = 5.0):
        try:
            return super().call(client, request, timeout)
        except RuntimeError as err:
            raise AssertionError(str(err)) from None


def set_params(h, client, params):
    assert client.wait_for_services(timeout_sec=5.0)
    future = client.set_parameters(params)
    assert h.spin_until(future.done, 5.0)
    return future.result().results


class FakeArm:
    """The arm's side by hand: publishes JointStates and a reference, records commands.

    ``ready``: it says, latched, that no stop is latched and torque acts on every joint
    (``servo_modes``), as the serial driver or the mock does once enabled, and repeats it
    with its samples as they do (``ServoModesPublisher.repeat``: a controller that lost the
    samples takes the word only from a message after the loss).
    """

    def __init__(self, h, q=(0.3, 0.2), qd=(0.0, 0.0), ready=True):
        self.h = h
        self.node = h.node('fake_arm')
        self.arm_side = announce_ready_arm(self.node, ['joint1', 'joint2'], 'fake_arm') \
            if ready else []
        self.pub = self.node.create_publisher(JointState, 'joint_states', QOS)
        self.ref_pub = self.node.create_publisher(JointTrajectory, 'reference', REFERENCE_QOS)
        self.commands = []
        self.node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                      lambda m: self.commands.append(list(m.data)), QOS)
        self.q, self.qd = list(q), list(qd)
        # Stamps in the node's clock (ROS time), as a real arm's would be.
        self.t = self._clock()

    def reference(self, p, v=(0.0, 0.0), a=(0.0, 0.0), names=('joint1', 'joint2')):
        msg = JointTrajectory(joint_names=list(names), points=[JointTrajectoryPoint(
            positions=list(p), velocities=list(v), accelerations=list(a))])
        msg.header.stamp.sec = int(self.t)
        msg.header.stamp.nanosec = int(round((self.t - int(self.t)) * 1e9))
        self.ref_pub.publish(msg)

    def _clock(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def state(self, dt=0.001, effort=(), names=('joint1', 'joint2'), q=None, qd=None,
              stamp=None):
        """Publish a JointState stamped ``dt`` [s] after the last, or at ``stamp`` [s].

        Never stamped behind the clock: a real arm's samples are fresh, and the controller
        refuses one older than max_sample_age.
        """
        self.t = max(self.t + dt, self._clock())
        t = self.t if stamp is None else stamp
        if self.arm_side:
            self.arm_side[1].repeat(time.monotonic())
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
    """Wait until the controller hears the arm: its samples, and its word (a ready FakeArm).

    That word: no stop is latched, and torque acts.
    """
    assert h.spin_until(lambda: ctrl.count_publishers('joint_states') >= 1
                        and arm.node.count_subscribers('effort_controller/commands') >= 1
                        and (not arm.arm_side or (ctrl.supervisor.estop_known and
                                                  ctrl.supervisor.arm_accepting)), 5.0)


DiagRecorder = DiagnosticsReader


def ros2_run_env(install, domain_id):
    """Return what sourcing install/setup.bash gives `ros2 run`: the package on the paths."""
    env = dict(os.environ)
    site = glob.glob(str(install / 'uwmanip' / 'lib' / 'python3*' / 'site-packages'))
    assert site, 'no site-packages in the install'
    env['PYTHONPATH'] = os.pathsep.join(site + [env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(install / 'uwmanip'),
                                                env.get('AMENT_PREFIX_PATH', '')])
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def node_of(cmd) -> str:
    """Return the node an executable of ours starts, with its ``__node`` and ``__ns`` remaps."""
    name, ns = os.path.basename(str(cmd[0])), ''
    for arg in cmd:
        if arg.startswith('__node:='):
            name = arg.split(':=', 1)[1]
        if arg.startswith('__ns:='):
            ns = arg.split(':=', 1)[1].rstrip('/')
    return f'{ns}/{name}'


_PR_SET_PDEATHSIG = 1  # prctl(2)
_LIBC = ctypes.CDLL(None, use_errno=True)


def _die_with_the_test_process() -> None:
    """Ask, in the child, for SIGKILL when the test process ends, however it ends.

    A faulthandler exit left whole stacks running at full speed, loading every run after.
    """
    _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


class Proc:
    """A started executable whose output is collected by a thread.

    ``ready`` is set once its node has published its parameter set on ``NODE/parameters``
    (latched; every node of ours does so when its parameters are in force), seen from a
    context of its own in the process's domain: a condition with a deadline, not its log.
    ``node`` None: ``node_of(cmd)``; False: no node to wait for.
    """

    live: List['Proc'] = []  # started and not yet seen to end: ``kill_survivors``

    def __init__(self, cmd, env, node=None) -> None:
        self.p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True,
                                  preexec_fn=_die_with_the_test_process)
        Proc.live.append(self)
        self.lines = []
        self.ready = threading.Event()
        self.reader = threading.Thread(target=self.read_lines, daemon=True)
        self.reader.start()
        self.node = node_of(cmd) if node is None else node
        if self.node:
            threading.Thread(target=self._watch, args=(int(env['ROS_DOMAIN_ID']),),
                             daemon=True).start()

    def _watch(self, domain_id: int, timeout: float = 60.0) -> None:
        from rcl_interfaces.msg import ParameterEvent

        from uwmanip_control.ros.qos import PARAMETERS_QOS
        session = Session(domain_id)
        try:
            got = []
            session.node('ready_probe').create_subscription(
                ParameterEvent, f'{self.node}/parameters', got.append, PARAMETERS_QOS)
            if session.spin_until(lambda: bool(got) or self.p.poll() is not None, timeout) \
                    and got:
                self.ready.set()
        finally:
            session.close()

    def read_lines(self) -> None:
        for line in self.p.stdout:
            self.lines.append(line)

    def stop(self, signum: int, timeout: float = 15.0) -> int:
        self.p.send_signal(signum)
        try:
            rc = self.p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            rc = self.p.wait()
        self.reader.join(timeout=5.0)
        return rc

    @property
    def output(self) -> str:
        return ''.join(self.lines)

    @classmethod
    def kill_survivors(cls) -> List[str]:
        """SIGKILL every process a test left running; return their commands.

        A test's teardown that failed early leaves a stack loading every later test, or
        sharing a later run's domain.
        """
        left = []
        for proc in cls.live:
            if proc.p.poll() is None:
                left.append(' '.join(os.path.basename(a) for a in proc.p.args[:1]))
                proc.p.kill()
                proc.p.wait()
        cls.live.clear()
        return left


class LifecycleCli:
    """``ros2 lifecycle set|get /NODE``: a managed node's lifecycle services."""

    def __init__(self, h: Harness, node: str = 'serial_driver',
                 client_node: Optional[Node] = None) -> None:
        self.h = h
        n = client_node or h.node(f'lifecycle_cli_{node}')
        self._change = n.create_client(ChangeState, f'/{node}/change_state')
        self._get = n.create_client(GetState, f'/{node}/get_state')

    def set(self, label: str) -> bool:  # noqa: A003 (the CLI's verb)
        """Trigger the transition ``label``; whether it succeeded."""
        assert self._change.wait_for_service(timeout_sec=10.0)
        request = ChangeState.Request(transition=Transition(label=label))
        return self.h.call(self._change, request, timeout=10.0).success

    def get(self) -> str:
        """Return the current state's label."""
        assert self._get.wait_for_service(timeout_sec=10.0)
        return self.h.call(self._get, GetState.Request(), timeout=10.0).current_state.label
