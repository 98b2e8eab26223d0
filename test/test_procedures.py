"""The operator's procedures end to end, as doc/vehicle.md and doc/first-wet-run.md write
them, with a safety envelope.

The serial chain as on the vehicle: the mock plays the servo board's firmware on a pty at
9600 bps, and serial_driver, controller and trajectory run as separate processes, started
as ``ros2 run`` starts them.  An operator node calls the services and watches what the
arm does.  The envelope, checked throughout: no COMMAND reaches servos that do not apply
it (the firmware counts any), no torque step beyond the bound, no joint faster than the
bound, never past the soft limits.
"""

import math
import os
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ros_harness import (DiagRecorder, FIVE_WAYPOINTS as WAYPOINTS, Harness, LifecycleCli,
                         Proc, ros2_run_env)
from uwmanip_control.core import hardware
from uwmanip_control.ros import servo_modes
from uwmanip_control.ros.estop import ACTIVE_TOPIC, ESTOP_QOS
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
from uwmanip_control.supervision.controller_params import from_yaml
from uwmanip_driver.supervision.servo_host import AT_REST_SPEED

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
CONFIG = os.path.join(REPO, 'config')
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
DDS_LEASE_S = 20.0  # [s] Fast DDS's default participant lease: a killed process's endpoints
# The bounds for the second after enable (the quick start holds them).
MAX_SPEED_AFTER_ENABLE = 1.0  # [rad/s]
MAX_TORQUE_STEP = 5.0  # [N m] between two consecutive commands
MAX_COMMAND_WHILE_DISABLED = 2.0  # [N m]
# Elsewhere no joint faster than its reference (the law's, ~/reference_joint_states) plus:
SPEED_MARGIN = 0.5  # [rad/s]
# The e-stop at the sine's speed: the drives' hold loops stop the arm within this [rad]
# (measured 0.040-0.052 rad before HOLD_TORQUE and the join; in doc/safety.md).
MAX_STOP_TRAVEL = 0.06
# A dead reference stream: the arm comes to rest within this of the last point [rad].
MAX_DEAD_STREAM_TRAVEL = 0.05
WAVE_MOTION = 0.035  # [rad] how far the waves move an arm the law holds still (0.03 measured)
# No two samples dated closer than the wire carries STATE frames (9600 bps, UART 3 % fast;
# less 50 us: the ROS and steady clocks are read together to 10-20 us, and NTP slews).
SHORTEST_SAMPLE_GAP = 18 * 10 / 9600 * (1.0 - hardware.UART_BAUD_TOLERANCE) - 50e-6
REFERENCE_REST_S = 2.5  # [s] from the stream's death to the reference at rest


def _seconds(t) -> float:
    """A builtin_interfaces Time or Duration in seconds."""
    return t.sec + t.nanosec * 1e-9


class Operator:
    """The operator's node: what they see (topics, diagnostics) and call (services)."""

    def __init__(self, h: Harness) -> None:
        self.h = h
        node = h.node('operator')
        self.node = node
        self.js: List[Tuple[float, List[float], List[float]]] = []  # (t, q, qd)
        self.js_stamps: List[float] = []  # [s] each one's header stamp, the sample instant
        self.cmds: List[Tuple[float, List[float]]] = []  # (t, torques)
        self.modes: List[Tuple[float, Dict[str, str], bool]] = []
        self.estop_active: List[Tuple[float, bool]] = []
        self.errors: List[Tuple[float, List[float]]] = []
        self.plan: List[Tuple[float, List[float]]] = []  # (point time [s], positions)
        # The law's reference: (t, the sample's stamp [s], q_r [rad], qd_r [rad/s]).
        self.ref: List[Tuple[float, float, List[float], List[float]]] = []
        node.create_subscription(JointState, 'joint_states', self._on_js, DEEP)
        node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                 lambda m: self.cmds.append((time.monotonic(), list(m.data))),
                                 DEEP)
        node.create_subscription(DiagnosticStatus, servo_modes.TOPIC, self._on_modes,
                                 servo_modes.QOS)
        node.create_subscription(Bool, ACTIVE_TOPIC, lambda m: self.estop_active.append(
            (time.monotonic(), bool(m.data))), ESTOP_QOS)
        node.create_subscription(JointState, '/controller/error', lambda m: self.errors.append(
            (time.monotonic(), list(m.position))), QOS)
        node.create_subscription(JointState, '/controller/reference_joint_states',
                                 self._on_ref, QOS)
        node.create_subscription(JointTrajectory, 'reference', self._on_plan, DEEP)
        self.diag = DiagRecorder(node)
        self.demand = node.create_publisher(Bool, 'emergency_stop', QOS)  # as typed by hand
        self.lifecycle = LifecycleCli(h, 'serial_driver', node)  # `ros2 lifecycle`
        self.release_client = node.create_client(Trigger, '/serial_driver/release')

    def _on_ref(self, m: JointState) -> None:
        self.ref.append((time.monotonic(), _seconds(m.header.stamp), list(m.position),
                         list(m.velocity)))

    def _on_plan(self, m: JointTrajectory) -> None:
        self.plan.append((_seconds(m.header.stamp) + _seconds(m.points[0].time_from_start),
                          list(m.points[0].positions)))

    def _on_js(self, m: JointState) -> None:
        # The arm's joints; the driver adds gripper_joint after them once STATUS came.
        self.js.append((time.monotonic(), list(m.position)[:2], list(m.velocity)[:2]))
        self.js_stamps.append(_seconds(m.header.stamp))

    def _on_modes(self, m: DiagnosticStatus) -> None:
        arm = servo_modes.parse(m)
        self.modes.append((time.monotonic(), arm.modes, arm.accepting))
        self.arm_limits = arm.limits

    def release(self):
        assert self.release_client.wait_for_service(timeout_sec=10.0)
        return self.h.call(self.release_client, Trigger.Request(), timeout=10.0)

    def mode_now(self) -> Optional[Tuple[Dict[str, str], bool]]:
        return self.modes[-1][1:] if self.modes else None

    def firmware_ignored(self) -> int:
        """COMMAND frames the board got while it could not apply them (estop or disabled)."""
        _, values = self.diag.values('mock arm')
        return sum(int(values[k]) for k in values if k.startswith('firmware_ignored_commands'))

    def since(self, t0: float, t1: float = float('inf')):
        """Samples and commands received in [t0, t1) of the monotonic clock."""
        js = [x for x in self.js if t0 <= x[0] < t1]
        cmds = [x for x in self.cmds if t0 <= x[0] < t1]
        return js, cmds


class Chain:
    """The processes of the serial chain, started and stopped as an operator would."""

    def __init__(self, install, domain_id: int, tmp_path) -> None:
        self.lib = install / 'uwmanip' / 'lib' / 'uwmanip'
        self.env = ros2_run_env(install, domain_id)
        self.port = str(tmp_path / 'uwarm')
        self.procs: Dict[str, Proc] = {}
        self.h = Harness(domain_id)
        self.op = Operator(self.h)

    def start(self, name: str, *args: str) -> Proc:
        proc = Proc([str(self.lib / name), *args], self.env, node=False)
        self.procs[name] = proc
        return proc

    def board(self) -> Proc:
        """The servo board powered (the mock's firmware on the pty)."""
        return self.start('mock_hardware', '--ros-args', '-p', f'serial_port:={self.port}',
                          '-p', 'baud:=9600')

    def driver(self) -> Proc:
        """As doc/vehicle.md starts it: serial_driver.yaml, the port set on the command line."""
        return self.start('serial_driver', '--ros-args', '--params-file',
                          os.path.join(CONFIG, 'serial_driver.yaml'), '-p',
                          f'port:={self.port}')

    def controller(self, *params: str) -> Proc:
        """serial_link.yaml, then ``params`` ('name:=value') on the command line."""
        extra = [x for p in params for x in ('-p', p)]
        return self.start('controller', '--ros-args', '--params-file',
                          os.path.join(CONFIG, 'serial_link.yaml'), *extra)

    def stop(self, name: str, sig=signal.SIGINT) -> int:
        return self.procs.pop(name).stop(sig)

    def close(self) -> None:
        for name in list(self.procs)[::-1]:
            if self.procs[name].p.poll() is None:
                self.stop(name)
        self.h.close()

    def output(self) -> str:
        return '\n'.join(f'--- {n}\n{p.output[-3000:]}' for n, p in self.procs.items())


@pytest.fixture
def chain(install, domain_id, tmp_path):
    c = Chain(install, domain_id, tmp_path)
    yield c
    c.close()


def _torque_steps(cmds) -> Tuple[float, float]:
    """The largest step [N m] between consecutive commands, and when it came (monotonic)."""
    taus = np.array([c[1] for c in cmds])
    if len(taus) < 2:
        return 0.0, float('nan')
    steps = np.max(np.abs(np.diff(taus, axis=0)), axis=1)
    k = int(np.argmax(steps))
    return float(steps[k]), cmds[k + 1][0]


def _within_soft_limits(js, limits) -> bool:
    q = np.array([x[1] for x in js])
    return all(np.all((q[:, i] >= lo) & (q[:, i] <= hi)) for i, (lo, hi) in enumerate(limits))


def quick_start(chain: Chain, profile: str = 'sine') -> float:
    """doc/vehicle.md, "The real arm", step by step; returns when the board shows the servos
    disabled and every node reports: the monotonic time then."""
    op = chain.op
    chain.board()
    chain.driver()
    chain.controller()
    chain.start('trajectory', *(['--ros-args', '-p', 'profile:=hold'] if profile == 'hold'
                                else []))
    assert chain.h.spin_until(
        lambda: op.mode_now() is not None and len(op.js) > 50 and
        op.diag.find('controller') is not None and op.diag.find('trajectory') is not None,
        30.0), chain.output()
    return time.monotonic()


def enable(chain: Chain) -> float:
    """``ros2 lifecycle set /serial_driver activate``: the board's word decides the answer."""
    assert chain.op.lifecycle.set('activate'), chain.output()
    assert chain.op.lifecycle.get() == 'active'
    return time.monotonic()


def at_speed(chain: Chain, speed: float = 0.35, timeout: float = 15.0) -> float:
    """Wait until a joint moves at least ``speed`` [rad/s]; the monotonic time then."""
    op = chain.op
    assert chain.h.spin_until(lambda: op.js and max(abs(v) for v in op.js[-1][2]) >= speed,
                              timeout), 'the arm never reached the speed'
    return time.monotonic()


def envelope(chain: Chain, t0: float, t1: float = float('inf')) -> Dict[str, float]:
    """The safety envelope over [t0, t1): the largest joint speed and reference speed
    [rad/s] and torque step [N m] (and how long after t0 it came), whether every sample was
    inside the soft limits, the shortest interval between joint_states stamps [s], and the
    COMMANDs the board got later than it could have told the host it would not apply them
    (all of them, ever)."""
    js, cmds = chain.op.since(t0, t1)
    stamps = [s for (t, _, _), s in zip(chain.op.js, chain.op.js_stamps) if t0 <= t < t1]
    soft = from_yaml(os.path.join(CONFIG, 'serial_link.yaml')).soft_limits.limits
    assert chain.h.spin_until(lambda: chain.op.diag.find('mock arm') is not None, 5.0)
    ref = [v for t, _, _, vs in chain.op.ref if t0 <= t < t1 for v in vs]
    step, step_at = _torque_steps(cmds)
    return {'speed': max((abs(v) for _, _, qd in js for v in qd), default=0.0),
            'ref_speed': max((abs(v) for v in ref), default=0.0),
            'torque_step': step, 'step_after': step_at - t0,
            'inside': _within_soft_limits(js, soft),
            'sample_gap': float(np.min(np.diff(stamps))) if len(stamps) > 1 else math.inf,
            'ignored': chain.op.firmware_ignored(), 'commands': len(cmds)}


def assert_rejoins(chain: Chain, since: float, timeout: float = 20.0) -> Dict[str, float]:
    """From the first command after ``since`` (monotonic [s]), two seconds keep the
    envelope: the loop runs, torque steps within the bound, no joint faster than its
    reference plus the margin; and nothing ever reached servos that could not apply it."""
    op = chain.op
    assert chain.h.spin_until(lambda: op.cmds and op.cmds[-1][0] > since, timeout), \
        chain.output()
    t_first = next(c[0] for c in op.cmds if c[0] > since)
    chain.h.spin_for(max(0.0, t_first + 2.0 - time.monotonic()))
    after = envelope(chain, t_first, t_first + 2.0)
    assert after['commands'] > 60 and after['torque_step'] <= MAX_TORQUE_STEP, after
    assert after['sample_gap'] >= SHORTEST_SAMPLE_GAP, after
    assert after['speed'] <= after['ref_speed'] + SPEED_MARGIN, after
    assert envelope(chain, 0.0)['ignored'] == 0
    return after


@pytest.mark.parametrize('profile', ['sine', 'hold'])
def test_the_quick_start_joins_the_arm_to_its_reference_without_a_kick(chain, profile):
    """doc/vehicle.md, "The real arm": serial_driver (inactive, servos disabled, as
    shipped), controller with serial_link.yaml, trajectory, then ``ros2 lifecycle set
    /serial_driver activate``.  While disabled nothing is commanded (the torque would not
    act: no wind-up); after activation the law starts from the torque the board holds the
    arm with and joins the reference from where the arm is."""
    op = chain.op
    t_start = quick_start(chain, profile)
    modes, accepting = op.mode_now()
    assert set(modes.values()) == {'DISABLED'} and not accepting
    chain.h.spin_for(3.0)  # the measurement: wind-up reached the limits within 3 s
    _, cmds = op.since(0.0)
    assert all(abs(x) <= MAX_COMMAND_WHILE_DISABLED for c in cmds for x in c[1]), cmds[-3:]
    assert cmds == [], 'commands while the servos were disabled'
    status, values = op.diag.values('controller')
    assert status is not None and 'not commanding' in status.message
    assert 'not enabled on this link (activate the driver' in status.message
    assert int(values['torque_off_samples']) > 100
    t_enable = enable(chain)
    chain.h.spin_for(8.0)
    # The driver hands the hold over once it has settled (a few tenths of a second): the
    # first second of torque control, and the hold before it.
    t_first = next(c[0] for c in op.cmds if c[0] > t_enable)
    assert t_first - t_enable < 2.5  # HOLD_SETTLE_MAX_S and the wire
    first = envelope(chain, t_enable, t_first + 1.0)
    assert first['commands'] > 30, chain.output()  # the loop runs (53 Hz at 9600 bps)
    assert first['speed'] <= MAX_SPEED_AFTER_ENABLE, first
    assert first['torque_step'] <= MAX_TORQUE_STEP, first
    whole = envelope(chain, t_start)
    assert whole['inside'] and whole['torque_step'] <= MAX_TORQUE_STEP and \
        whole['ignored'] == 0, whole
    # Joined: the tracking error of the last two seconds is the tuned set's (0.03 rad RMS).
    tail = np.array([e for t, e in op.errors if t > t_enable + 6.0])
    assert len(tail) > 50 and np.max(np.abs(tail)) < 0.15, np.max(np.abs(tail), axis=0)


def _set(chain: Chain, node: str, **values) -> None:
    """``ros2 param set /<node> name value`` for each; every one must be accepted."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(chain.op.node, node)
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    assert chain.h.spin_until(future.done, 10.0)
    assert all(r.successful for r in future.result().results), future.result()


def _at_rest(chain: Chain, seconds: float = 0.5, timeout: float = 30.0) -> None:
    """Wait until no joint moved faster than AT_REST_SPEED for ``seconds``."""
    op = chain.op

    def still() -> bool:
        js, _ = op.since(time.monotonic() - seconds)
        return len(js) > 10 and max(abs(v) for _, _, qd in js for v in qd) < AT_REST_SPEED
    assert chain.h.spin_until(still, timeout), 'the arm never came to rest'


def test_the_first_wet_run_as_the_checklist_writes_it(chain):
    """doc/first-wet-run.md, "The checklist", step by step on the serial chain (what a mock cannot
    do, moving a joint by hand, is left to the operator): the driver alone, the zero, the
    limits, the e-stop drill, enable and a slow setpoint with low gains, then the paper's
    trajectory with the full gains, the envelope kept throughout."""
    op = chain.op
    t_start = time.monotonic()
    # 1. Wiring, driver alone: the servos stay disabled; the link is healthy.
    chain.board()
    chain.driver()
    assert chain.h.spin_until(lambda: op.diag.value('servo link', 'state_rate_hz') is not None
                              and len(op.js) > 100, 30.0), chain.output()
    # about 53 Hz, as the checklist says: a diagnostics window that began before the link
    # was up, or a host stall, reads lower, so the operator looks again

    def rate_ok() -> bool:
        _, values = op.diag.values('servo link')
        return 'servo_rx_errors' in values and \
            float(values['state_rate_hz']) == pytest.approx(53.3, rel=0.1)
    assert chain.h.spin_until(rate_ok, 10.0), op.diag.values('servo link')
    status, values = op.diag.values('servo link')
    assert status.level == DiagnosticStatus.OK, status.message
    assert int(values['servo_rx_errors']) == 0 and values['enabled'] == 'False'
    assert set(op.mode_now()[0].values()) == {'DISABLED'}
    # 2. Zero: the links hang at rest; set_zero reports the offsets and applies them.  The
    # waves swing the free links a little: refused while one moves, the operator tries
    # again, as its message says.
    zero = op.node.create_client(Trigger, '/serial_driver/set_zero')
    for _ in range(20):
        _at_rest(chain)
        resp = chain.h.call(zero, Trigger.Request(), timeout=10.0)
        if resp.success:
            break
        assert 'wait until the arm is still' in resp.message, resp.message
    assert resp.success and 'position_offsets' in resp.message, resp.message
    assert chain.h.spin_until(lambda: max(abs(q) for q in op.js[-1][1]) < 0.02, 5.0)
    # 3. Limits: the driver's (published on servo_modes) hold the soft limits of the
    # controller and the trajectory, which refuse limits outside them.
    assert chain.h.spin_until(lambda: op.modes and not op.modes[-1][2], 5.0)
    chain.controller('k1:=1.0', 'k2:=2.0')
    chain.start('trajectory', '--ros-args', '-p', 'profile:=setpoint', '-p',
                'target:=[0.3, 0.3]', '-p', 'move_duration:=10.0')
    assert chain.h.spin_until(lambda: op.diag.find('controller') is not None and
                              op.diag.find('trajectory') is not None and
                              'not enabled' in op.diag.find('controller').message and
                              op.diag.values('trajectory')[1].get('arm_limits_known') ==
                              'True', 30.0), chain.output()
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    for node in ('controller', 'trajectory'):
        client = AsyncParameterClient(op.node, node)
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter('position_limits',
                                                  value=[-3.0, 3.0, -2.0, 2.0])])
        assert chain.h.spin_until(future.done, 10.0)
        (r,) = future.result().results
        assert not r.successful and "not inside the arm side's" in r.reason, (
            node, r, op.arm_limits)
    # 4. E-stop drill: latched, as doc/first-wet-run.md types it; every node reports it; released.
    latched = op.node.create_publisher(Bool, 'emergency_stop', ESTOP_QOS)
    latched.publish(Bool(data=True))
    assert chain.h.spin_until(lambda: op.estop_active and op.estop_active[-1][1], 5.0)
    assert chain.h.spin_until(lambda: all(
        'emergency stop' in (op.diag.find(n).message if op.diag.find(n) else '')
        for n in ('servo link', 'controller', 'trajectory')), 5.0), [
            op.diag.find(n).message for n in ('servo link', 'controller', 'trajectory')]
    assert not op.lifecycle.set('activate')  # refused while the stop is latched
    assert op.lifecycle.get() == 'inactive'
    latched.publish(Bool(data=False))
    chain.h.spin_for(0.3)
    assert op.release().success
    assert chain.h.spin_until(lambda: op.estop_active and not op.estop_active[-1][1], 5.0)
    # 5. Enable and the slow setpoint with low gains: the arm moves to [0.3, 0.3] rad.
    t_enable = enable(chain)
    chain.h.spin_for(13.0)
    q = np.array(op.js[-1][1])
    assert np.all(np.abs(q - 0.3) < 0.05), q
    # (the handover from the board's hold is the quick start's test; here the links were
    # swinging free in the waves when enabled, and the hold's torque the law starts from can
    # be a HOLD_TORQUE report old: the envelope from half a second after the first command)
    t_first = next(c[0] for c in op.cmds if c[0] > t_enable)
    slow = envelope(chain, t_first + 0.5)
    assert slow['speed'] <= slow['ref_speed'] + SPEED_MARGIN, slow
    assert slow['torque_step'] <= MAX_TORQUE_STEP and slow['inside'], slow
    assert slow['sample_gap'] >= SHORTEST_SAMPLE_GAP, slow
    # 6. The paper's trajectory (Eq. 21), then the full gains.
    gains = from_yaml(os.path.join(CONFIG, 'serial_link.yaml')).config
    _set(chain, 'trajectory', profile='sine')
    chain.h.spin_for(4.0)
    t_full = time.monotonic()
    _set(chain, 'controller', k1=list(gains.k1), k2=list(gains.k2))
    chain.h.spin_for(4.0)
    full = envelope(chain, t_full)
    assert full['commands'] > 150 and full['torque_step'] <= MAX_TORQUE_STEP, full
    assert full['speed'] <= full['ref_speed'] + SPEED_MARGIN, full
    tail = np.array([e for t, e in op.errors if t > t_full + 2.0])
    assert len(tail) > 50 and np.max(np.abs(tail)) < 0.15, np.max(np.abs(tail), axis=0)
    whole = envelope(chain, t_start)
    assert whole['inside'] and whole['ignored'] == 0, whole


HIDE_EXTRAS = """
import sys


class _HideStudyExtras:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('numba', 'matplotlib', 'rosbags'):
            raise ModuleNotFoundError(f'No module named {name!r} (not on the vehicle)')
        return None


sys.meta_path.insert(0, _HideStudyExtras())
"""


def test_the_serial_chain_runs_without_the_study_extras(chain, tmp_path):
    """The vehicle installs what the nodes import: with numba, matplotlib and rosbags
    unimportable in every process, the four nodes start and the quick start works."""
    hide = tmp_path / 'hide'
    hide.mkdir()
    (hide / 'sitecustomize.py').write_text(HIDE_EXTRAS)
    chain.env['PYTHONPATH'] = os.pathsep.join([str(hide), chain.env['PYTHONPATH']])
    for extra in ('numba', 'matplotlib', 'rosbags'):  # (the hiding works)
        probe = subprocess.run([sys.executable, '-c', f'import {extra}'], env=chain.env,
                               capture_output=True, text=True, timeout=60)
        assert probe.returncode != 0 and 'not on the vehicle' in probe.stderr, extra
    quick_start(chain)
    enable(chain)
    at_speed(chain)
    assert_rejoins(chain, time.monotonic())
    for name, proc in chain.procs.items():
        assert proc.p.poll() is None, (name, proc.output[-2000:])


def test_the_estop_drill_at_the_papers_speed_and_the_release(chain):
    """The e-stop drill: ``ros2 topic pub --once /emergency_stop std_msgs/msg/Bool
    "{data: true}"`` (volatile, as typed) while the arm moves at the sine's speed: the arm
    stops within the bound; ``~/release`` is refused while the demand is true, then ends
    the stop, and the law joins the reference again from where the arm stands."""
    op = chain.op
    t_start = quick_start(chain)
    enable(chain)
    t_stop = at_speed(chain)
    q_stop = op.js[-1][1]
    op.demand.publish(Bool(data=True))
    assert chain.h.spin_until(lambda: op.estop_active and op.estop_active[-1][1], 3.0)
    chain.h.spin_for(1.5)
    js, cmds = op.since(t_stop, t_stop + 1.0)
    travel = max(abs(q[i] - q_stop[i]) for _, q, _ in js for i in range(2))
    assert travel <= MAX_STOP_TRAVEL, travel
    js, _ = op.since(t_stop + 1.0)
    assert max(abs(v) for _, _, qd in js for v in qd) < AT_REST_SPEED  # standing in waves
    # Commands stop within one controller round trip of the stop becoming active.
    t_active = next(t for t, on in op.estop_active if on)
    assert not [c for c in op.cmds if c[0] > t_active + 0.1]
    assert not op.release().success  # the demand is still true
    op.demand.publish(Bool(data=False))
    chain.h.spin_for(0.3)
    assert op.release().success
    assert_rejoins(chain, time.monotonic())
    whole = envelope(chain, t_start)
    assert whole['inside'] and whole['ignored'] == 0, whole


def test_a_controller_killed_mid_motion_and_started_again_joins_without_a_kick(chain):
    op = chain.op
    quick_start(chain)
    enable(chain)
    at_speed(chain)
    chain.stop('controller', signal.SIGKILL)  # the process dies: no goodbye
    t_kill = time.monotonic()
    # The driver's command watchdog holds the arm (0.1 s; seen late once on a loaded host:
    # a deadline, then the arm held still for half a second).
    assert chain.h.spin_until(
        lambda: op.mode_now()[0] == {'joint1': 'HOLD', 'joint2': 'HOLD'}, 3.0), op.mode_now()
    t_held = max(time.monotonic(), t_kill + 1.0)
    chain.h.spin_for(t_held + 0.5 - time.monotonic())
    js, _ = op.since(t_held, t_held + 0.5)
    speeds = sorted(max(abs(v) for v in qd) for _, _, qd in js)
    assert speeds[len(speeds) // 2] < AT_REST_SPEED  # held (the median: waves move it)
    chain.controller()
    # The killed process's publisher stays in the graph until DDS's participant lease ends
    # (Fast DDS: 20 s), and while two publishers show the driver holds the arm (one
    # commander): the new controller commands once the dead one is gone.
    assert_rejoins(chain, time.monotonic(), timeout=DDS_LEASE_S + 10.0)


def test_a_trajectory_killed_mid_motion_stops_the_arm_at_its_last_point_and_rejoins(chain):
    """The reference stream dies at the sine's peak speed (the trajectory node killed): the
    controller slows the reference along the points already sent (0.5 s ahead) to rest at
    the last one, and the arm comes to rest within 0.05 rad of it, smoothly (the
    envelope); the node started again is joined from where the arm stands."""
    op = chain.op
    t_start = quick_start(chain)
    enable(chain)
    at_speed(chain, 0.5)
    chain.stop('trajectory', signal.SIGKILL)
    t_kill, t_kill_stamp = time.monotonic(), time.time()
    chain.h.spin_for(4.0)
    # The last point the controller got is the reference it comes to hold (what this
    # process saw of the killed node's stream can end earlier: a busy test process had
    # taken its points 0.3 s late, and a dead writer sends nothing again).  When it rests
    # is judged by the samples' stamps, not by when this process took them.
    last = op.ref[-1][2]
    held = [all(abs(a - b) < 1e-9 for a, b in zip(p, last)) for _, _, p, _ in op.ref]
    first_held = len(held)
    while first_held > 0 and held[first_held - 1]:
        first_held -= 1
    rest_after = op.ref[first_held][1] - t_kill_stamp
    # Slowed along the 0.5 s of points ahead it rests within a second; a join from the arm
    # still under way (enabled a second before the kill) decays onto it in its own time
    # (measured 0.7 s, and 1.8 s with the join).
    assert rest_after <= REFERENCE_REST_S, rest_after
    assert max(abs(v) for _, _, _, vs in op.ref[first_held:] for v in vs) < 1e-3
    assert abs(last[1] - last[0] / 3.0) < 1e-3, last  # on Eq. 21's path (0.6 / 0.2 sin)
    # At rest: the last second of the four.  (From 1.0 s after the reference rested, a
    # loaded CI host still had the arm settling: 0.11 rad away at most, 0.02-0.035 rad by
    # the median.)
    js, _ = op.since(t_kill + 3.0)
    qs = np.array([q for _, q, _ in js]) - np.array(last)
    rest, away = np.abs(np.median(qs, axis=0)), np.max(np.abs(qs), axis=0)
    worst = js[int(np.argmax(np.max(np.abs(qs), axis=1)))][0] - t_kill
    # Where it rests (the median): measured 0.001-0.007 rad from the last point in 4 runs;
    # the waves move the arm about it by up to 0.064 rad (the law's own error in waves).
    assert np.all(rest <= MAX_DEAD_STREAM_TRAVEL), (rest, away, last, worst)
    assert np.all(away <= MAX_DEAD_STREAM_TRAVEL + WAVE_MOTION), (rest, away, last, worst)
    stop = envelope(chain, t_kill, t_kill + 4.0)
    # (measured: torque steps 0.73-0.94 N m, no joint faster than its reference)
    assert stop['torque_step'] <= MAX_TORQUE_STEP and stop['inside'], stop
    assert stop['speed'] <= stop['ref_speed'] + SPEED_MARGIN, stop
    status, _ = op.diag.values('controller')
    assert 'reference' in status.message, status.message  # the timeout is reported
    chain.start('trajectory')
    assert_rejoins(chain, time.monotonic())
    whole = envelope(chain, t_start)
    assert whole['inside'] and whole['ignored'] == 0, whole


def test_an_unplugged_link_is_not_enabled_again_until_the_operator_says_so(chain):
    op = chain.op
    quick_start(chain)
    enable(chain)
    at_speed(chain)
    unplug = op.node.create_client(Trigger, '/mock_hardware/disconnect')
    assert chain.h.call(unplug, Trigger.Request(), timeout=10.0).success  # 1 s unplugged
    t_unplug = time.monotonic()
    assert chain.h.spin_until(lambda: op.js and op.js[-1][0] > t_unplug + 1.0, 10.0)
    chain.h.spin_for(2.0)  # the link is back
    t_back = time.monotonic()
    chain.h.spin_for(1.0)
    modes, accepting = op.mode_now()
    assert not accepting and set(modes.values()) <= {'HOLD'}, (modes, accepting)
    assert not [c for c in op.cmds if c[0] > t_back]  # nothing commanded on its own
    assert_rejoins(chain, enable(chain))


def test_a_servo_fault_holds_the_arm_and_clear_faults_resumes_without_a_kick(chain):
    op = chain.op
    quick_start(chain)
    enable(chain)
    at_speed(chain, 0.2)
    alarm = op.node.create_client(Trigger, '/mock_hardware/servo_alarm')
    assert chain.h.call(alarm, Trigger.Request(), timeout=10.0).success
    assert chain.h.spin_until(lambda: op.mode_now()[0].get('joint1') == 'FAULT', 5.0)
    t_fault = time.monotonic()
    chain.h.spin_for(1.0)
    assert not [c for c in op.cmds if c[0] > t_fault + 0.1]  # torque would not act
    status, _ = op.diag.values('servo link')
    assert status.level == DiagnosticStatus.ERROR and 'fault' in status.message
    clear = op.node.create_client(Trigger, '/serial_driver/clear_faults')
    assert chain.h.call(clear, Trigger.Request(), timeout=10.0).success
    assert_rejoins(chain, t_fault + 1.0)


def test_a_driver_killed_mid_motion_and_started_again_waits_for_the_operator(chain):
    """The driver process dies mid-motion: the board holds on host silence, the controller
    stops on the lost feedback; the new driver reads the board back, commands nothing until
    ``~/enable``, and then the law joins from where the arm stands."""
    op = chain.op
    quick_start(chain)
    enable(chain)
    at_speed(chain)
    chain.stop('serial_driver', signal.SIGKILL)
    t_kill = time.monotonic()
    chain.h.spin_for(1.5)
    chain.driver()
    assert chain.h.spin_until(lambda: op.modes and op.modes[-1][0] > t_kill + 1.5 and
                              op.js and op.js[-1][0] > t_kill + 1.5, 20.0), chain.output()
    chain.h.spin_for(1.0)
    modes, accepting = op.mode_now()
    assert not accepting and set(modes.values()) == {'HOLD'}, (modes, accepting)
    t_back = time.monotonic()
    chain.h.spin_for(0.5)
    assert not [c for c in op.cmds if c[0] > t_back]  # nothing on its own
    assert_rejoins(chain, enable(chain))


def test_a_law_switch_and_a_gain_change_mid_motion_keep_the_envelope(chain):
    """``ros2 param set /controller law nrlsmc``, back to ``tde_nrlsmc``, then a gain, at
    the sine's speed: bumpless (the core's blend): no torque step in the change beyond the
    bound or the law's own, no joint faster than its reference plus the margin, the soft
    limits kept.  (TDE-SMC with these gains has no linear term: the check calls its TDE
    loop marginal over the link, and it chatters by its epsilon Mbar.)"""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    op = chain.op
    t_start = quick_start(chain)
    enable(chain)
    at_speed(chain)
    client = AsyncParameterClient(op.node, 'controller')
    assert client.wait_for_services(timeout_sec=10.0)
    for params in ([Parameter('law', value='nrlsmc')], [Parameter('law', value='tde_nrlsmc')],
                   [Parameter('k2', value=[6.0, 20.0])]):
        t0 = time.monotonic()
        future = client.set_parameters(params)
        assert chain.h.spin_until(future.done, 10.0)
        assert all(r.successful for r in future.result().results), future.result()
        chain.h.spin_for(3.0)
        change = envelope(chain, t0, t0 + 1.0)
        own = envelope(chain, t0 + 1.0, t0 + 3.0)  # the new law's own steps, in motion
        assert change['commands'] > 30 and own['commands'] > 60, (change, own)
        assert change['torque_step'] <= max(MAX_TORQUE_STEP, 1.1 * own['torque_step']), \
            (change, own)
        assert change['speed'] <= change['ref_speed'] + SPEED_MARGIN, change
    whole = envelope(chain, t_start)
    assert whole['inside'] and whole['ignored'] == 0, whole


def test_a_waypoint_trajectory_on_the_serial_chain_arrives_and_keeps_the_envelope(chain):
    """``ros2 topic pub -1 /trajectory/joint_trajectory ...`` at 9600 bps with
    serial_link.yaml: five points from the hold, ``~/goal_status`` counting them and saying
    arrived; every point passed within the link set's tracking (0.1 rad here, where the
    lockstep test holds goal_tolerance), and the envelope all the way."""
    op = chain.op
    said = []
    op.node.create_subscription(DiagnosticStatus, '/trajectory/goal_status', said.append,
                                REFERENCE_QOS)
    pub = op.node.create_publisher(JointTrajectory, '/trajectory/joint_trajectory', QOS)
    t_start = quick_start(chain, 'hold')
    enable(chain)
    assert chain.h.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
    chain.h.spin_for(1.0)
    msg = JointTrajectory(joint_names=['joint1', 'joint2'])
    for t, q in WAYPOINTS:
        point = JointTrajectoryPoint(positions=list(q))
        point.time_from_start.sec = int(t)
        msg.points.append(point)
    pub.publish(msg)
    t_sent = time.monotonic()

    def state() -> str:
        return said[-1].values[0].value if said else ''
    assert chain.h.spin_until(lambda: state() == 'arrived', 60.0), [s.message for s in said]
    values = [{kv.key: kv.value for kv in s.values} for s in said]
    assert values[0]['state'] == 'moving' and values[-1]['points_passed'] == '5/5', values
    # The trajectory began at the node's frontier, lookahead (0.5 s) after it was sent.
    start = t_sent + 0.5
    for t, q in WAYPOINTS:
        js, _ = op.since(start + t - 0.05, start + t + 0.05)
        assert js, t
        assert np.all(np.abs(np.array(js[len(js) // 2][1]) - q) < 0.1), (t, js[len(js) // 2])
    whole = envelope(chain, t_start)
    assert whole['inside'] and whole['ignored'] == 0, whole
    moving = envelope(chain, t_sent + 1.0, start + WAYPOINTS[-1][0])
    assert moving['torque_step'] <= MAX_TORQUE_STEP, moving
    assert moving['speed'] <= moving['ref_speed'] + SPEED_MARGIN, moving
