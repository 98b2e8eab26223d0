"""Attacks from another process on the colcon-installed executables, started as `ros2 run` does.

The mock arm (real time, waves off, held at 1.0 / 0.5 rad where gravity needs about
9 / 2 N m) and a controller run as processes; this test process is the attacker and the
observer.  Each case reproduces a failure of the hostile-input review and holds its fix.
"""

import signal
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ros_harness import DiagRecorder, Harness, Proc, ros2_run_env
from uwmanip_control.ros import joint_state_cdr
from uwmanip_control.ros.qos import QOS

HELD = '[1.0, 0.5]'  # [rad] initial joint angles, 0 = hanging down


class Observer:
    """Joint states and the controller's applied torques: (receive time, effort), and by
    stamp (ROS time, which in the real-time mock is the wall clock) in ``*_stamped``.

    Both 1 kHz streams are taken serialised and decoded when read: decoding 2,000 messages
    a second in this process fell behind after the controller's restart on a busy host,
    and a deep reliable queue then never caught up (none of the samples after the restart
    arrived within 20 s).
    """

    def __init__(self, h: Harness) -> None:
        node = h.node('observer')
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        self._raw = {'js': [], 'applied': []}
        self._decoded = {'js': [], 'applied': []}
        node.create_subscription(JointState, 'joint_states', self._taker('js'), deep, raw=True)
        node.create_subscription(JointState, '/controller/torque_applied',
                                 self._taker('applied'), deep, raw=True)
        self.diag = DiagRecorder(node)
        self.node = node

    def _taker(self, kind: str):
        raw = self._raw[kind]
        return lambda data: raw.append((time.monotonic(), data))

    def _stream(self, kind: str):
        """[(receive time, stamp [s], effort [N m])], decoded up to the newest taken."""
        raw, done = self._raw[kind], self._decoded[kind]
        for t, data in raw[len(done):]:
            m = joint_state_cdr.decode(data)
            # the arm's joints (the mock's joint_states carry gripper_joint after them)
            done.append((t, m.sec + m.nanosec * 1e-9, list(m.effort)[:2]))
        return done

    def pairs(self, kind: str, by_stamp: bool = False):
        """[(receive time, or stamp, effort)] of ``kind`` ('js' or 'applied')."""
        return [(s if by_stamp else t, e) for t, s, e in self._stream(kind)]

    js = property(lambda self: self.pairs('js'))
    js_stamped = property(lambda self: self.pairs('js', True))
    applied = property(lambda self: self.pairs('applied'))
    applied_stamped = property(lambda self: self.pairs('applied', True))

    def newer_than(self, kind: str, since: float, enough: int) -> int:
        """How many of the newest messages of ``kind`` are stamped after ``since`` [s],
        counted from the newest back and up to ``enough`` (cheap to poll)."""
        n = 0
        for _, stamp, _ in reversed(self._stream(kind)):
            if stamp <= since or n >= enough:
                break
            n += 1
        return n

    def newest_stamp(self, kind: str) -> float:
        """The stamp [s] of the newest message taken of ``kind`` ('js' or 'applied')."""
        stream = self._stream(kind)
        return stream[-1][1] if stream else float('-inf')


@pytest.fixture
def stack(install, domain_id):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    env = ros2_run_env(install, domain_id)
    procs = [Proc([str(lib / 'mock_hardware'), '--ros-args', '-p', 'waves_enabled:=false',
                   '-p', f'initial_positions:={HELD}'], env)]
    assert procs[0].ready.wait(30.0), procs[0].output
    h = Harness(domain_id)
    obs = Observer(h)

    def start_controller(*args: str) -> Proc:
        p = Proc([str(lib / 'controller'), *args], env)
        procs.append(p)
        assert p.ready.wait(30.0), p.output
        return p
    try:
        yield h, obs, start_controller
    finally:
        h.close()
        for p in procs:
            if p.p.poll() is None:
                p.stop(signal.SIGINT)


def _commanding(h: Harness, obs: Observer, timeout: float = 20.0,
                since: Optional[float] = None) -> None:
    """Spin until 500 commands stamped after ``since`` (wall time [s]; default: now) have
    arrived: a loaded host delivers seconds late, so a count alone can be a dead
    controller's."""
    since = time.time() if since is None else since
    assert h.spin_until(lambda: obs.newer_than('applied', since, 500) >= 500, timeout), \
        'no commands'


def test_a_controller_killed_and_restarted_starts_from_the_held_torque(stack):
    """kill -9, the servos hold, restart: the first command is the holding torque, no step.

    Before the fix the restarted law began from Mbar u alone: the applied torque stepped
    by the whole holding torque (-9.0 / -2.1 N m in the review).
    """
    h, obs, start_controller = stack
    first = start_controller()
    _commanding(h, obs)
    h.spin_for(2.0)  # settled at the arm's first position
    first.p.kill()
    first.p.wait(timeout=10.0)
    t_kill = time.time()  # by stamps from here: a loaded host delivers in bursts
    h.spin_for(1.0)  # the mock's servos hold on their 0.1 s command timeout
    t_restart = time.time()
    start_controller()
    _commanding(h, obs, since=t_restart)
    t_first = min(t for t, _ in obs.applied_stamped if t > t_restart)
    # A loaded host delivers the 1 kHz samples late (CI: none after t_first - 0.3 s had
    # arrived when the 500th command had): wait for those the step check reads.
    assert h.spin_until(lambda: obs.newest_stamp('js') > t_first + 0.3, 20.0)
    js = sorted(obs.js_stamped)
    holding = np.array([e for t, e in js if t_kill + 0.5 < t < t_first and len(e) == 2])
    assert len(holding) > 100
    held = holding[-1]
    # The servos hold against gravity (how much depends on where the arm had swung to
    # before the first controller caught it: the mock starts with no command).
    assert np.max(np.abs(held)) > 0.3, held
    # The first command the observer saw is the measured torque plus Mbar u (u ~ 0: the
    # reference holds where the arm is), not Mbar u alone.
    first_tau = np.array(next(e for t, e in obs.applied_stamped if t == t_first))
    assert np.all(np.abs(first_tau - held) < 0.25 * np.abs(held) + 0.1), (first_tau, held)
    eff = np.array([e for t, e in js if t > t_first - 0.3 and len(e) == 2])
    steps = np.max(np.abs(np.diff(eff, axis=0)), axis=0)
    assert np.all(steps < 0.25 * np.abs(held) + 0.1), (steps, held)  # 1 ms samples


def test_one_future_stamped_sample_from_another_process_stops_nothing(stack):
    """One JointState 1e6 s ahead: refused and counted; the real samples go on being served."""
    h, obs, start_controller = stack
    start_controller()
    _commanding(h, obs)
    attacker = h.node('attacker').create_publisher(JointState, 'joint_states', QOS)
    assert h.spin_until(lambda: obs.diag.value('mock arm', 'command_timeouts') is not None, 5.0)
    timeouts = obs.diag.value('mock arm', 'command_timeouts')
    msg = JointState(name=['joint1', 'joint2'], position=[1.0, 0.5], velocity=[0.0, 0.0])
    msg.header.stamp.sec = int(time.time() + 1e6)
    assert h.spin_until(lambda: attacker.get_subscription_count() >= 2, 5.0)
    attacker.publish(msg)
    assert h.spin_until(lambda: (obs.diag.value('controller', 'rejected_future_stamp') or 0)
                        >= 1, 5.0)
    _commanding(h, obs)
    h.spin_for(1.2)  # one more diagnostics period
    # Never silent for the mock's 0.1 s command timeout (before the fix: 108-114 ms).
    assert obs.diag.value('mock arm', 'command_timeouts') == timeouts


def test_a_second_controller_process_makes_the_arm_hold_until_it_goes(stack):
    h, obs, start_controller = stack
    start_controller()
    _commanding(h, obs)
    second = start_controller('--ros-args', '-r', '__node:=controller2')

    def mock_level():
        st = obs.diag.find('mock arm')
        return (st.level, st.message) if st else (None, '')
    assert h.spin_until(lambda: mock_level()[0] == DiagnosticStatus.ERROR and
                        'second commander' in mock_level()[1], 10.0), mock_level()
    assert obs.diag.values('mock arm')[1]['servo_mode'] == 'HOLD'
    mine = '/controller: controller'
    assert h.spin_until(lambda: (obs.diag.value(mine, 'other_commanders') or 0) >= 1, 5.0)
    assert second.stop(signal.SIGINT) == 0
    assert h.spin_until(lambda: mock_level()[0] == DiagnosticStatus.OK, 10.0), mock_level()
    assert obs.diag.values('mock arm')[1]['servo_mode'] == 'TORQUE'


def test_a_huge_joint_state_from_another_process_does_not_stall_the_loop(stack):
    """10^5 names (1.5 MB): refused undecoded and counted; the loop never misses the timeout.

    Before the size cap the controller decoded each one (10^5 Python strings): on a host
    loaded with three busy processes the mock then saw 1-5 command timeouts.
    """
    h, obs, start_controller = stack
    start_controller()
    _commanding(h, obs)
    attacker = h.node('attacker').create_publisher(JointState, 'joint_states', QOS)
    assert h.spin_until(lambda: attacker.get_subscription_count() >= 2, 5.0)
    assert h.spin_until(lambda: obs.diag.value('mock arm', 'command_timeouts') is not None, 5.0)
    timeouts = obs.diag.value('mock arm', 'command_timeouts')
    n = 100_000
    huge = JointState(name=[f'j{i}' for i in range(n)], position=[0.0] * n,
                      velocity=[0.0] * n)
    huge.header.stamp.sec = int(time.time())
    # The topic keeps the last 100 samples (100 ms at 1 kHz): a loaded host can drop a huge
    # one from the controller's queue before it is taken.  So each is published after the
    # previous one was counted (or a 2 s wait), until five have been refused.

    def rejected() -> int:
        return obs.diag.value('controller', 'rejected_oversize') or 0
    published = 0
    while rejected() < 5 and published < 40:
        before = rejected()
        attacker.publish(huge)
        published += 1
        h.spin_until(lambda: rejected() > before, 2.0)
    assert rejected() >= 5, (rejected(), published)
    _commanding(h, obs)
    # The mock, the judge of command silence, never timed out.  (This process's own gaps
    # say little: it spends tens of ms serialising each 10^5-name message.)
    h.spin_for(1.2)
    assert obs.diag.value('mock arm', 'command_timeouts') == timeouts
