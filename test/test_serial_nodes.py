"""controller <-> serial_driver <-> pty <-> mock firmware, at 9600 bps, with faults."""

import math
import os

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from ros_harness import DiagRecorder, Harness, LifecycleCli
from uwmanip_control.controller_node import ControllerNode
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.params_file import node_values
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.ros import gripper as gripper_ros
from uwmanip_control.ros.estop import ESTOP_QOS
from uwmanip_control.ros.qos import QOS
from uwmanip_control.study import engine
from uwmanip_control.study.loop import Link
from uwmanip_control.study.scenarios import experiment_scenario, tracking_scenario
from uwmanip_control.supervision.controller_params import from_yaml
from uwmanip_control.trajectory_node import TrajectoryNode
from uwmanip_driver.link import protocol as p
from uwmanip_driver.mock.mock_hardware_node import MockHardwareNode
from uwmanip_driver.serial_driver_node import SerialDriverNode

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
DATA = os.path.join(os.path.dirname(__file__), 'data')
WIRE_HZ = 9600 / 10 / p.frame_bytes(p.FrameType.STATE)


@pytest.fixture
def link(domain_id, tmp_path):
    h = Harness(domain_id)
    path = str(tmp_path / 'uwarm')
    mock = h.add(MockHardwareNode, {'serial_port': path, 'baud': 9600, 'waves_enabled': True})
    drv = h.add(SerialDriverNode, {'port': path, 'autostart': 'active',
                                   'reconnect_initial': 0.05, 'reconnect_max': 0.4})
    h.path = path
    yield h, mock, drv
    h.close()


class Recorder(DiagRecorder):
    """Diagnostics plus every joint_states message."""

    def __init__(self, node):
        super().__init__(node)
        self.js = []
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(JointState, 'joint_states', self.js.append, deep)


HOLD_SAMPLES = 10  # samples a hold may carry no effort (until HOLD_TORQUE: 1 in a fresh-clone run)


@pytest.mark.parametrize('config,sway,lead', [
    (os.path.join(CONFIG, 'serial_link.yaml'), False, False),
    (os.path.join(CONFIG, 'serial_link_sway.yaml'), True, False),
    (os.path.join(DATA, 'sway_compensated.yaml'), True, True)], ids=['plain', 'sway', 'lead'])
def test_the_whole_chain_closes_the_loop_at_9600_bps(link, config, sway, lead):
    """The tuned sets over the chain as shipped: serial_link.yaml (TDE carried 5.5 ms ahead,
    the reference previewed 70 / 230 ms, no latency compensation), and the set tuned for
    the vehicle's sway (5.2 ms, 183 / 248 ms), the mock swaying as in Section 5's
    scenario; and an earlier sway-tuned set with the latency compensation (lead_time = the
    link's latency, shipped before the search's margins).

    (The previous serial_link.yaml with the compensation was a set the check calls unstable:
    it followed its simulation to 1.02-1.36x on a quiet or loaded host and 1.54x on a busier
    one, so it was not held to a bound here.)
    """
    h, mock, drv = link
    if sway:  # the Section 5 scenario: the sway, and the waves at 1.5 Hz
        scn = experiment_scenario()
        mock.set_parameters([Parameter('sway_amplitude', value=scn.sway.amplitude),
                             Parameter('sway_frequency', value=1.0 / scn.sway.period),
                             Parameter('wave_period', value=scn.waves.tp)])
    else:
        scn = tracking_scenario()
    ctrl = h.add(ControllerNode, node_values(config, 'controller'))
    h.add(TrajectoryNode)
    rec = Recorder(h.node('observer'))
    errors = []
    h.nodes[-1].create_subscription(JointState, '/controller/error',
                                    lambda m: errors.append(list(m.position)), QOS)
    # Torque control takes over once the hold after enable has settled, and the reference
    # joins from the arm (the simulation has neither): the 9 s compared begin after both.
    assert h.spin_until(lambda: len(errors) > 0 and not ctrl.supervisor.reference.joining,
                        20.0)
    joined = drv.decoder.error_total  # joining a stream mid-frame may cost one frame
    assert joined <= 2
    errors.clear()
    in_torque = len(rec.js)  # the samples from here on: torque control
    h.spin_for(9.0)
    assert h.spin_until(lambda: rec.values('servo link')[0] is not None, 3.0)
    e = np.array(errors)
    n = len(e)
    # The loop's rate against the wire's (53.3 Hz) is the link benchmark's to hold
    # (uwmanip-bench --suite link); here the loop has to have run.
    assert n > 100
    tail = e[int(0.4 * n):]  # after the reaching phase
    rmse = np.sqrt(np.mean(tail ** 2, axis=0))
    # Against the link simulation of the same 9 s window (the mock's defaults are the
    # Section 4.3 scenario's): 0.016 / 0.022 rad for serial_link.yaml, 0.065 / 0.049 rad for
    # the sway set in Section 5's, 0.122 / 0.089 for the earlier sway set.  The chain is
    # within 1.5x of it, the bar; real time on a shared machine adds jitter.
    shipped = from_yaml(config).config
    sim = engine.run(scn, Law.TDE_NRLSMC, duration=9.0, config=shipped,
                     **Link.from_baud(9600).timing())
    sim_e = sim.q_ref - sim.q
    sim_tail = np.sqrt(np.mean(sim_e[int(0.4 * len(sim_e)):] ** 2, axis=0))
    # The bar holds on a link the driver calls healthy.  On one it calls degraded (its
    # latency p99 or rate short of their bounds: this shared host under load, where four
    # nodes share one process) the loop may be up to 2x its simulation: here under two busy
    # loops it was 0.97-1.52x (the sway set; 0.9-1.1x on a quiet host).
    degraded = bool(rec.values('servo link')[1].get('link_degraded'))
    bar = 2.0 if degraded else 1.5
    assert np.all(rmse < bar * sim_tail), (rmse, sim_tail, degraded)
    assert ctrl.core.config.lead_time == shipped.lead_time == (
        pytest.approx(Link.from_baud(9600).timing()['latency'], abs=1e-6) if lead else 0.0)
    assert ctrl.core.config.tde_lead_time == shipped.tde_lead_time
    # TDE carried at most 5.5 ms ahead (off in the earlier sway set): the 15 ms of
    # the sets tuned with a 2 ms latency margin went unstable under load (README).
    assert shipped.tde_lead_time < 0.006
    # The preview reaches the law: joint i's reference taken reference_lead_time_i ahead.
    assert ctrl.core.config.reference_lead_time == shipped.reference_lead_time
    assert (mock.arm.arm.sway is not None) == sway
    # No sample refused, but for one a stall of this shared host delayed past
    # max_sample_age (skipped, not answered late).
    assert ctrl.rejects.total == ctrl.rejects.counts.get('late_sample', 0) <= 5
    assert drv.decoder.error_total == joined
    # Applied torque rebuilt in every sample under torque control, but in a hold: the hold
    # reports none until the board's HOLD_TORQUE.  One comes before torque control (after
    # enable), and one after a stall of this shared host of more than feedback_timeout (the
    # controller stops, the servos hold on their command timeout; seen in a fresh-clone run).
    without = [k for k, m in enumerate(rec.js[in_torque:]) if len(m.effort) != len(m.name)]
    stalls = ctrl.counters['feedback_timeouts']
    assert len(without) <= HOLD_SAMPLES * stalls, (in_torque, len(rec.js), without, stalls)
    st, values = rec.values('servo link')
    # OK, or WARN only for a degraded link (this process runs all four nodes on a shared
    # host, so its rate or latency may fall short of the WARN bounds: 90 %, 2 ms p99).
    assert (st.level, bool(values['link_degraded'])) in (
        (DiagnosticStatus.OK, False), (DiagnosticStatus.WARN, True)), (st.message, values)
    assert float(values['state_rate_hz']) > 0.0 and float(values['latency_p99_ms']) > 0.0


def test_injected_corruption_is_counted_and_survived(link):
    h, mock, drv = link
    assert h.spin_until(lambda: drv.counters['state_frames'] > 20, 10.0)
    mock.set_parameters([Parameter('fault_garbage_prob', value=0.3),
                         Parameter('fault_bitflip_prob', value=0.3),
                         Parameter('fault_drop_prob', value=0.2)])
    before = drv.counters['state_frames']
    h.spin_for(3.0)
    got = drv.counters['state_frames'] - before
    fw = mock.link.counters
    assert fw['bits_flipped'] > 10 and fw['garbage_bytes'] > 50 and fw['frames_dropped'] > 10
    assert drv.decoder.errors['crc_errors'] > 0
    assert drv.decoder.errors['garbage_bytes'] >= fw['garbage_bytes']
    assert drv.decoder.lost.get(p.FrameType.STATE, 0) > 10
    assert got > 0.4 * WIRE_HZ * 3.0  # still streaming between the bad frames


def test_stall_disconnect_and_reconnect(link):
    h, mock, drv = link
    rec = Recorder(h.node('observer'))
    assert h.spin_until(lambda: drv.counters['state_frames'] > 20, 10.0)
    mock.set_parameters([Parameter('fault_stall', value=True)])
    assert h.spin_until(lambda: drv.counters['state_timeouts'] == 1, 3.0)
    assert h.spin_until(lambda: rec.values('servo link')[0] is not None and
                        rec.values('servo link')[0].level == DiagnosticStatus.ERROR, 3.0)
    mock.set_parameters([Parameter('fault_stall', value=False)])
    n = drv.counters['state_frames']
    assert h.spin_until(lambda: drv.counters['state_frames'] > n + 20, 5.0)
    # Unplug: the driver notices, backs off, reconnects when the device is back.
    client = h.nodes[-1].create_client(Trigger, '/mock_hardware/disconnect')
    assert h.call(client, Trigger.Request()).success
    assert h.spin_until(lambda: not drv.transport.connected, 3.0)
    assert h.spin_until(lambda: drv.transport.connected, 8.0)
    n = drv.counters['state_frames']
    assert h.spin_until(lambda: drv.counters['state_frames'] > n + 20, 5.0)
    assert drv.transport.reconnects >= 1 and mock.link.counters['disconnects'] == 1
    assert drv.transport.failures >= 2  # it retried while the device was gone, with backoff
    assert drv.transport.failures < 40  # ... and did not spin


def test_command_safety_timeout_hold_and_shutdown(link):
    h, mock, drv = link
    probe = h.node('probe')
    pub = probe.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    assert h.spin_until(lambda: drv.counters['state_frames'] > 10 and
                        drv.count_publishers('effort_controller/commands') >= 1 and
                        drv.host.accepts_commands(), 10.0)  # (the hold has settled)
    hold = list(mock.arm.arm.holding_torque(mock.arm.state[:2]))
    for _ in range(10):
        pub.publish(Float64MultiArray(data=[100.0, hold[1]]))  # clamped to 28 N m
        pub.publish(Float64MultiArray(data=[float('nan'), 0.0]))  # rejected
        h.spin_for(0.02)
    assert h.spin_until(lambda: drv.counters['commands_sent'] >= 10, 3.0)
    assert drv.counters['commands_clamped'] >= 10 and drv.rejects.counts['non_finite'] >= 10
    assert h.spin_until(lambda: mock.link.firmware.decoder.frames > 10, 3.0)
    assert max(abs(x) for x in mock.arm.applied) <= 28.0
    # Commands stop: the driver sends HOLD, the servos hold.
    assert h.spin_until(lambda: drv.counters['holds_sent'] == 1, 2.0)
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.HOLD, 2.0)
    # Disable and enable through the service.
    client = probe.create_client(SetBool, '/serial_driver/enable')
    assert h.call(client, SetBool.Request(data=False)).success
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.DISABLED, 2.0)
    assert h.call(client, SetBool.Request(data=True)).success
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.HOLD, 2.0)
    # The gripper moves on command and out-of-range targets are refused.
    gp = probe.create_publisher(Float64, 'gripper/command', QOS)
    h.spin_until(lambda: gp.get_subscription_count() > 0, 3.0)
    gp.publish(Float64(data=0.5))
    gp.publish(Float64(data=5.0))
    assert h.spin_until(lambda: abs(mock.link.firmware.gripper.position - 0.5) < 1e-3, 3.0)
    assert drv.rejects.counts['gripper_range'] == 1
    # Shutdown: HOLD goes out before the port closes.
    mock.arm.command([1.0, 1.0], mock.sim_time)
    assert mock.arm.mode is ServoMode.TORQUE
    h.executor.remove_node(drv)
    h.nodes.remove(drv)
    drv.destroy_node()
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.HOLD, 2.0)


def test_servo_faults_are_surfaced(link):
    h, mock, drv = link
    rec = Recorder(h.node('observer'))
    assert h.spin_until(lambda: drv.counters['state_frames'] > 10, 10.0)
    with mock.lock:
        mock.arm.faults = [int(p.Fault.OVER_TEMPERATURE), 0]
    assert h.spin_until(lambda: drv.status is not None and drv.status.faults[0] ==
                        p.Fault.OVER_TEMPERATURE, 3.0)
    assert h.spin_until(lambda: rec.values('servo link')[0] is not None and
                        rec.values('servo link')[0].level == DiagnosticStatus.ERROR, 3.0)
    _, values = rec.values('servo link')
    assert 'OVER_TEMPERATURE' in values['joint1_faults']
    client = h.nodes[-1].create_client(Trigger, '/serial_driver/clear_faults')
    assert h.call(client, Trigger.Request()).success
    assert h.spin_until(lambda: drv.status.faults == (0, 0, 0), 3.0)


def test_port_and_baud_are_read_only(link):
    h, mock, drv = link
    for name, value in (('port', '/dev/ttyS0'), ('baud', 115200)):
        (r,) = drv.set_parameters([Parameter(name, value=value)])
        assert not r.successful and 'read-only' in r.reason


def test_a_second_commander_makes_the_driver_send_hold(link):
    """Two publishers: HOLD, commands refused; then one answering each sample twice: one
    commander, accepted."""
    h, mock, drv = link
    rec = Recorder(h.node('observer'))
    relay = h.node('relay')
    pub = relay.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    answers = {'per_state': 1}

    def answer(_msg):
        hold = list(mock.arm.arm.holding_torque(mock.arm.state[:2]))
        for _ in range(answers['per_state']):
            pub.publish(Float64MultiArray(data=hold))
    relay.create_subscription(JointState, 'joint_states', answer, QOS)
    assert h.spin_until(lambda: drv.counters['commands_sent'] > 20, 10.0)
    assert mock.arm.mode is ServoMode.TORQUE and drv.commanders.conflicts == 0
    second = h.node('commander_b')
    other = second.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    assert h.spin_until(lambda: drv.commanders.conflict, 5.0)
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.HOLD, 2.0)
    sent = drv.counters['commands_sent']
    h.spin_for(0.5)
    assert drv.counters['commands_sent'] == sent  # refused while two command
    assert h.spin_until(lambda: rec.values('servo link')[0] is not None and
                        rec.values('servo link')[0].level == DiagnosticStatus.ERROR, 3.0)
    second.destroy_publisher(other)
    assert h.spin_until(lambda: not drv.commanders.conflict, 5.0)
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 3.0)
    # One commander faster than the states (ros2_control's manager at 100 Hz against the
    # link's 53 Hz): accepted, the link sending the newest of each pair (conflated).
    answers['per_state'] = 2
    conflated = drv.counters['commands_conflated']
    h.spin_for(2.0)
    assert not drv.commanders.conflict and drv.commanders.conflicts == 1
    assert drv.counters['commands_conflated'] > conflated + 20
    assert mock.arm.mode is ServoMode.TORQUE


def test_set_zero_over_the_link_makes_the_current_pose_zero(link):
    h, mock, drv = link
    rec = Recorder(h.node('observer'))
    assert h.spin_until(lambda: drv.counters['state_frames'] > 20 and drv.status is not None,
                        10.0)
    client = h.nodes[-1].create_client(Trigger, '/serial_driver/set_zero')
    r = h.call(client, Trigger.Request())
    assert r.success and 'position_offsets' in r.message, r.message
    assert drv.settings.position_offsets == pytest.approx(list(mock.arm.state[:2]), abs=2e-3)
    n = len(rec.js)
    assert h.spin_until(lambda: len(rec.js) > n + 10, 3.0)
    # The reported pose is the arm's less the new offsets (the waves move the held arm by
    # a few mrad, so "near zero" alone would not tell), and near zero: the servos hold.
    offsets = np.array(drv.settings.position_offsets)
    arm = rec.js[-1].position[:2]  # (then the gripper_joint)
    assert np.allclose(arm, np.array(mock.arm.state[:2]) - offsets, atol=5e-4)
    assert np.allclose(arm, [0.0, 0.0], atol=5e-3)
    pub = h.nodes[-1].create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    h.spin_until(lambda: pub.get_subscription_count() > 0, 3.0)
    pub.publish(Float64MultiArray(data=[0.0, 0.0]))
    assert h.spin_until(lambda: drv.counters['commands_sent'] >= 1, 3.0)
    r = h.call(client, Trigger.Request())
    assert not r.success and 'torque is being commanded' in r.message


def test_an_emergency_stop_goes_over_the_link_as_estop_and_release_frames(link):
    h, mock, drv = link
    probe = h.node('operator')
    stop = probe.create_publisher(Bool, 'emergency_stop', ESTOP_QOS)
    active = []
    probe.create_subscription(Bool, 'emergency_stop/active', lambda m: active.append(m.data),
                              ESTOP_QOS)
    pub = probe.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    assert h.spin_until(lambda: drv.counters['state_frames'] > 10 and
                        drv.host.accepts_commands(), 10.0)  # (the hold has settled)
    hold = list(mock.arm.arm.holding_torque(mock.arm.state[:2]))
    pub.publish(Float64MultiArray(data=hold))
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 3.0)
    stop.publish(Bool(data=True))
    assert h.spin_until(lambda: mock.link.firmware.estop is p.EstopAction.HOLD, 3.0)
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.HOLD and active and active[-1], 3.0)
    sent = drv.counters['commands_sent']
    for _ in range(5):
        pub.publish(Float64MultiArray(data=hold))
        h.spin_for(0.02)
    assert drv.counters['commands_sent'] == sent  # refused while stopped
    assert h.spin_until(lambda: drv.host.last_state is not None and drv.host.last_state.estop,
                        3.0)  # the servos report the latch
    client = probe.create_client(Trigger, '/serial_driver/release')
    assert not h.call(client, Trigger.Request()).success  # the topic is still true
    stop.publish(Bool(data=False))
    h.spin_for(0.2)
    assert h.call(client, Trigger.Request()).success
    assert h.spin_until(lambda: mock.link.firmware.estop is None and not active[-1], 3.0)
    assert mock.arm.mode is ServoMode.HOLD  # holding until commanded
    pub.publish(Float64MultiArray(data=hold))
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 3.0)


def _streaming(link):
    """The chain streaming with the arm enabled: a recorder, a command publisher and the
    torque that holds the arm where it is."""
    h, mock, drv = link
    rec = Recorder(h.node('observer'))
    pub = h.nodes[-1].create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    assert h.spin_until(lambda: drv.counters['state_frames'] > 10 and
                        drv.host.accepts_commands(), 10.0)  # enabled, the hold settled
    return h, mock, drv, rec, pub, list(mock.arm.arm.holding_torque(mock.arm.state[:2]))


def test_past_its_limit_a_joint_holds_shows_limit_and_enable_is_refused(link):
    """Elbow pushed out at 11 N m with no controller: the firmware holds it just past its
    2.4 rad limit (LIMIT), the driver refuses further outward torque and a new enable."""
    h, mock, drv, rec, pub, hold = _streaming(link)

    def push():
        pub.publish(Float64MultiArray(data=[hold[0], 11.0]))
    h.nodes[-1].create_timer(0.02, push)
    assert h.spin_until(lambda: drv.host.last_state is not None and
                        drv.host.last_state.limits[1], 15.0)
    assert h.spin_until(lambda: drv.rejects.counts.get('beyond_limit', 0) > 0, 3.0)
    n = len(rec.js)
    h.spin_for(1.0)
    # Held where it passed the limit (raw torque, no soft band: it may overshoot first):
    # the elbow's median speed over that second.  Both joints hold now (the driver's HOLD
    # for the outward command holds the shoulder too, and commands wait for the hold to
    # settle), and the waves move the held elbow up to 0.06 rad/s there (measured).
    speeds = sorted(abs(m.velocity[1]) for m in rec.js[n:])
    assert 2.4 <= mock.arm.state[1] < 2.4 + 0.05 and speeds[len(speeds) // 2] < 0.1
    assert h.spin_until(lambda: rec.values('servo link')[1].get('joint2_limit') == 'True',
                        3.0)
    client = h.nodes[-1].create_client(SetBool, '/serial_driver/enable')
    assert not h.call(client, SetBool.Request(data=True)).success  # outside its limits


def test_a_burst_of_commands_is_conflated_on_the_link_never_queued(link):
    """COMMAND takes 9.4 ms at 9600 bps: three commands at once send the first and then
    only the newest, never a queue (the burst is what a late executor delivers)."""
    h, mock, drv, rec, pub, hold = _streaming(link)

    def burst():
        for k in range(3):
            pub.publish(Float64MultiArray(data=[hold[0] + 0.01 * k, hold[1]]))
    h.nodes[-1].create_timer(0.06, burst)  # 50 commands/s: within the commander bound
    h.spin_for(2.0)
    sent, conflated = drv.counters['commands_sent'], drv.counters['commands_conflated']
    assert conflated >= 10 and sent <= 2 * (sent + conflated) // 3 + 2, (sent, conflated)
    assert not drv.commanders.conflict
    n = len(rec.js)
    h.spin_for(0.5)
    late = rec.js[n:]
    assert late and sum(len(m.effort) == len(m.name) for m in late) >= 0.9 * len(late)


# ---------------------------------------------------------------- the board's word, e-stop
@pytest.fixture
def board(domain_id, tmp_path):
    """The mock firmware on a pty and a driver as shipped (servos left disabled)."""
    h = Harness(domain_id)
    path = str(tmp_path / 'uwarm')
    mock = h.add(MockHardwareNode, {'serial_port': path, 'baud': 9600, 'waves_enabled': False})
    h.path = path
    yield h, mock
    h.close()


def _driver(h, **params):
    values = {'port': h.path, 'reconnect_initial': 0.05, 'reconnect_max': 0.4}
    values.update(params)
    return h.add(SerialDriverNode, values)


def _ignored(mock):
    return sum(mock.link.firmware.ignored_commands.values())


class Operator:
    """Services, the e-stop topics and a command publisher, as an operator's terminal."""

    def __init__(self, h):
        self.h = h
        n = h.node('operator')
        self.enable_client = n.create_client(SetBool, '/serial_driver/enable')
        self.release_client = n.create_client(Trigger, '/serial_driver/release')
        self.typed = n.create_publisher(Bool, 'emergency_stop', QOS)  # `ros2 topic pub`
        self.latched = n.create_publisher(Bool, 'emergency_stop', ESTOP_QOS)
        self.cmd = n.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
        self.active = []
        n.create_subscription(Bool, 'emergency_stop/active', lambda m: self.active.append(
            m.data), ESTOP_QOS)

    def enable(self, on=True):
        return self.h.call(self.enable_client, SetBool.Request(data=on))

    def release(self):
        return self.h.call(self.release_client, Trigger.Request())

    def command(self, tau, times=5):
        for _ in range(times):
            self.cmd.publish(Float64MultiArray(data=list(tau)))
            self.h.spin_for(0.02)


def _up(h, drv):
    assert h.spin_until(lambda: drv.host.version_ok and drv.host.reading is not None, 10.0)


def test_enable_is_what_the_board_shows_and_a_board_that_ignores_it_is_never_commanded(board):
    h, mock = board
    mock.link.firmware.board_faults.ignore_enable = True
    drv = _driver(h)
    op = Operator(h)
    _up(h, drv)
    r = op.enable()
    assert not r.success and 'did not enable' in r.message and 'DISABLED' in r.message
    assert not drv.host.enabled and not drv.host.armed
    op.command([1.0, 0.5])
    assert drv.counters['commands_sent'] == 0 and _ignored(mock) == 0
    level, message, _ = drv.host.state()
    assert level == 'error' and 'did not enable' in message
    mock.link.firmware.board_faults.ignore_enable = False
    r = op.enable()
    assert r.success and 'HOLD' in r.message  # the board's word: enabling starts holding
    assert h.spin_until(lambda: drv.host.hold_torque is not None, 3.0)  # 2.1: hold torque


@pytest.mark.parametrize('faults', [{'version': None}, {'version': (3, 0), 'version_delay': 2}])
def test_no_enable_and_no_command_before_a_version_of_the_drivers_major(board, faults):
    """A board that never answers VERSION_REQUEST, and one that answers 3.0 two frames late:
    neither is ever enabled or commanded, even with autostart active."""
    h, mock = board
    for k, v in faults.items():
        setattr(mock.link.firmware.board_faults, k, v)
    drv = _driver(h, autostart='active')
    op = Operator(h)
    assert h.spin_until(lambda: drv.counters['state_frames'] > 40, 10.0)
    assert not op.enable().success
    op.command([1.0, 0.5])
    fw = mock.link.firmware
    assert mock.arm.mode is ServoMode.DISABLED and _ignored(mock) == 0
    assert drv.counters['commands_sent'] == 0 and fw.decoder.frames >= 1
    assert drv.host.state()[0] in ('warn', 'error')


def test_a_stop_typed_by_hand_is_heard_and_a_true_then_false_still_latches(board):
    h, mock = board
    drv = _driver(h, autostart='active')
    op = Operator(h)
    assert h.spin_until(lambda: drv.host.enabled, 10.0)
    op.typed.publish(Bool(data=True))  # volatile, as `ros2 topic pub` sends it
    assert h.spin_until(lambda: drv.estop.active and mock.link.firmware.estop is not None,
                        3.0)
    op.typed.publish(Bool(data=False))
    assert h.spin_until(lambda: not drv.estop.latch.demand, 3.0)
    assert op.release().success
    assert h.spin_until(lambda: not drv.estop.active, 3.0)
    for _ in range(5):  # a stop is an event: a true replaced at once by a false latches
        op.latched.publish(Bool(data=True))
        op.latched.publish(Bool(data=False))
        assert h.spin_until(lambda: drv.estop.active, 3.0)
        h.spin_for(0.1)
        assert op.release().success
        assert h.spin_until(lambda: not drv.estop.active, 3.0)
    assert drv.estop.latch.engagements == 6


def test_the_boards_own_estop_is_the_systems_and_release_sends_release(board):
    h, mock = board
    drv = _driver(h, autostart='active')
    op = Operator(h)
    assert h.spin_until(lambda: drv.host.enabled, 10.0)
    with mock.lock:
        mock.link.firmware.press_estop()  # the stop button on the board
    assert h.spin_until(lambda: op.active and op.active[-1] and drv.estop.active, 3.0)
    op.command([1.0, 0.5])
    assert _ignored(mock) == 0 and drv.counters['commands_sent'] == 0
    r = op.enable()
    assert not r.success and 'emergency stop' in r.message
    r = op.release()
    assert r.success and 'released' in r.message
    assert h.spin_until(lambda: mock.link.firmware.estop is None and not op.active[-1], 3.0)
    assert mock.arm.mode is ServoMode.HOLD  # nothing moves on RELEASE itself


def test_a_driver_restarted_during_a_stop_keeps_it_and_a_power_cycled_board_gets_it_again(
        board):
    h, mock = board
    drv = _driver(h, autostart='active', estop_action='disable')
    op = Operator(h)
    assert h.spin_until(lambda: drv.host.enabled, 10.0)
    op.latched.publish(Bool(data=True))
    assert h.spin_until(lambda: mock.link.firmware.estop is p.EstopAction.DISABLE, 3.0)
    op.latched.publish(Bool(data=False))
    h.remove(drv)  # the driver killed and started again during the stop
    drv = _driver(h, estop_action='disable')
    assert h.spin_until(lambda: drv.estop.active and drv.host.board_estop, 10.0)  # read back
    op.command([1.0, 0.5])
    assert _ignored(mock) == 0 and drv.counters['commands_sent'] == 0
    with mock.lock:
        mock.link.firmware.power_cycle()  # the board lost power during the stop
    assert h.spin_until(lambda: drv.counters['estops_resent'] >= 1 and
                        mock.link.firmware.estop is not None, 5.0)
    h.spin_for(0.5)
    assert mock.arm.mode is ServoMode.DISABLED  # never enabled again on its own
    assert _ignored(mock) == 0


def test_a_link_that_comes_back_never_reenables_the_arm_on_its_own(board):
    h, mock = board
    drv = _driver(h)
    op = Operator(h)
    _up(h, drv)
    assert op.enable().success
    assert h.spin_until(drv.host.accepts_commands, 5.0)  # the hold has settled
    op.command(list(mock.arm.arm.holding_torque(mock.arm.state[:2])))
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 3.0)
    mock.link.disconnect(0.3)  # unplugged for 0.3 s
    assert h.spin_until(lambda: drv.transport.reconnects >= 1 and drv.host.version_ok, 10.0)
    h.spin_for(0.3)
    assert not drv.host.armed and drv.host.enabled  # the board held; nobody re-enabled
    sent = drv.counters['commands_sent']
    op.command([1.0, 0.5])
    assert drv.counters['commands_sent'] == sent and mock.arm.mode is ServoMode.HOLD
    assert op.enable().success  # the operator decides
    assert h.spin_until(drv.host.accepts_commands, 5.0)
    op.command(list(mock.arm.arm.holding_torque(mock.arm.state[:2])))
    assert drv.counters['commands_sent'] > sent


def _servo_link(h, rec, predicate, timeout=5.0):
    """Wait for a 'servo link' status (published at 1 Hz) that satisfies ``predicate``."""
    return h.spin_until(lambda: rec.values('servo link')[0] is not None and
                        predicate(*rec.values('servo link')), timeout)


def test_ros2_lifecycle_drives_the_driver_configure_activate_deactivate_cleanup(board):
    """The managed driver on the mock firmware, as ``ros2 lifecycle set`` drives it: each
    state is what the board shows (port, VERSION, modes) and what goes to the servos."""
    h, mock = board
    drv = _driver(h, autostart='unconfigured')
    op, cli, rec = Operator(h), LifecycleCli(h), Recorder(h.node('observer'))
    fw = mock.link.firmware
    assert cli.get() == 'unconfigured'
    h.spin_for(0.5)
    assert not drv.transport.connected and fw.decoder.frames == 0  # the port stays closed
    assert _servo_link(h, rec, lambda s, v: s.level == DiagnosticStatus.WARN and
                       'unconfigured' in s.message and v['lifecycle_state'] == 'unconfigured')
    r = op.enable()
    assert not r.success and 'unconfigured' in r.message

    assert cli.set('configure') and cli.get() == 'inactive'
    assert drv.host.version_ok and drv.host.reading is not None  # checked before inactive
    assert mock.arm.mode is ServoMode.DISABLED
    n = len(rec.js)
    op.command([1.0, 0.5])
    assert len(rec.js) > n and drv.counters['commands_sent'] == 0  # read, never commanded
    assert _servo_link(h, rec, lambda s, v: s.level == DiagnosticStatus.OK and
                       v['lifecycle_state'] == 'inactive')

    assert cli.set('activate') and cli.get() == 'active'
    assert mock.arm.mode is ServoMode.HOLD  # the board's word: enabled, holding
    assert h.spin_until(drv.host.accepts_commands, 5.0)  # the hold has settled
    op.command(list(mock.arm.arm.holding_torque(mock.arm.state[:2])))
    assert drv.counters['commands_sent'] > 0 and mock.arm.mode is ServoMode.TORQUE

    assert cli.set('deactivate') and cli.get() == 'inactive'
    assert h.spin_until(lambda: mock.arm.mode is ServoMode.HOLD, 3.0)  # deactivate holds
    sent = drv.counters['commands_sent']
    op.command([1.0, 0.5])
    assert drv.counters['commands_sent'] == sent and mock.arm.mode is ServoMode.HOLD

    assert cli.set('cleanup') and cli.get() == 'unconfigured'
    assert not drv.transport.connected
    h.spin_for(0.2)
    n = len(rec.js)
    h.spin_for(0.5)
    assert len(rec.js) == n  # nothing read with the port closed

    assert cli.set('configure') and cli.get() == 'inactive'  # the port opens again
    assert cli.set('shutdown') and cli.get() == 'finalized'
    assert mock.arm.mode is ServoMode.DISABLED and not drv.transport.connected  # disabled


def test_activate_is_refused_during_an_emergency_stop_and_the_node_stays_inactive(board):
    h, mock = board
    drv = _driver(h)  # autostart inactive, as shipped
    op, cli = Operator(h), LifecycleCli(h)
    assert h.spin_until(lambda: drv.lifecycle.value == 'inactive', 10.0)
    op.latched.publish(Bool(data=True))
    assert h.spin_until(lambda: drv.estop.active, 3.0)
    assert not cli.set('activate') and cli.get() == 'inactive'
    assert mock.arm.mode is ServoMode.DISABLED
    op.latched.publish(Bool(data=False))
    assert op.release().success
    # STATE frames sampled before RELEASE arrived still show the board's stop: activate is
    # refused until the board's word has changed
    assert h.spin_until(lambda: not drv.estop.active and not drv.host.board_estop, 3.0)
    assert cli.set('activate') and cli.get() == 'active'


def test_a_board_of_another_protocol_after_a_replug_takes_the_error_transition(board):
    """The board swapped for one speaking 3.0 while the arm is active: a fault this link
    cannot recover from.  The servos hold, the port closes, diagnostics say why, and the
    driver waits for a person (configure again) with nothing commanded."""
    h, mock = board
    drv = _driver(h, autostart='active')
    cli, rec = LifecycleCli(h), Recorder(h.node('observer'))
    assert h.spin_until(lambda: drv.lifecycle.value == 'active', 10.0)
    sent = drv.counters['commands_sent']
    mock.link.firmware.board_faults.version = (3, 0)
    mock.link.disconnect(0.3)
    assert h.spin_until(lambda: drv.lifecycle.value == 'unconfigured', 10.0)
    assert cli.get() == 'unconfigured' and not drv.transport.connected
    assert _servo_link(h, rec, lambda s, v: s.level == DiagnosticStatus.ERROR and
                       'protocol 3.0' in s.message)
    assert mock.arm.mode is ServoMode.HOLD and drv.counters['commands_sent'] == sent
    assert not cli.set('configure') and cli.get() == 'unconfigured'  # still the wrong board
    mock.link.firmware.board_faults.version = p.PROTOCOL_VERSION
    assert cli.set('configure') and cli.get() == 'inactive'


def test_autostart_configures_once_the_board_appears(domain_id, tmp_path):
    """The vehicle's computer boots before the arm's power: configure fails with the reason
    (ERROR in diagnostics) and is retried at the backoff until the board answers."""
    h = Harness(domain_id)
    try:
        h.path = str(tmp_path / 'uwarm')
        drv = _driver(h)
        rec = Recorder(h.node('observer'))
        assert _servo_link(h, rec, lambda s, v: s.level == DiagnosticStatus.ERROR and
                           'configure failed: cannot open' in s.message)
        assert drv.lifecycle.value == 'unconfigured'
        h.add(MockHardwareNode, {'serial_port': h.path, 'baud': 9600, 'waves_enabled': False})
        assert h.spin_until(lambda: drv.lifecycle.value == 'inactive', 10.0)
        assert drv.host.version_ok and not drv.host.armed
    finally:
        h.close()


def test_the_shipped_params_files_on_a_healthy_arm_give_ok_in_every_node(domain_id, tmp_path):
    """config/ as shipped (the mock firmware's, the driver's, the link's gains, Eq. 21) on
    a healthy arm, activated and tracking: every node's diagnostics say OK, so an operator
    never learns to ignore yellow."""
    h = Harness(domain_id)
    try:
        path = str(tmp_path / 'uwarm')
        mock = node_values(os.path.join(CONFIG, 'mock_hardware.yaml'), 'mock_hardware')
        h.add(MockHardwareNode, {**mock, 'serial_port': path, 'baud': 9600})
        driver = node_values(os.path.join(CONFIG, 'serial_driver.yaml'), 'serial_driver')
        drv = h.add(SerialDriverNode, {**driver, 'port': path})
        h.add(ControllerNode, node_values(os.path.join(CONFIG, 'serial_link.yaml'),
                                          'controller'))
        h.add(TrajectoryNode, node_values(os.path.join(CONFIG, 'trajectory.yaml'),
                                          'trajectory'))
        rec = Recorder(h.node('observer'))
        assert h.spin_until(lambda: drv.lifecycle.value == 'inactive', 10.0)
        assert LifecycleCli(h).set('activate')
        names = ('servo link', 'controller', 'trajectory', 'mock arm')

        def levels():
            return {n: (rec.values(n)[0].level, rec.values(n)[0].message)
                    if rec.values(n)[0] is not None else None for n in names}

        def healthy() -> bool:
            """OK everywhere; the driver may warn of a loaded host (link_degraded), which
            is the computer's state, not the arm's or its configuration's."""
            out = levels()
            if any(v is None for v in out.values()):
                return False
            host = rec.values('servo link')[1].get('link_degraded', '')
            return all(v[0] == DiagnosticStatus.OK or
                       (n == 'servo link' and host and v[0] == DiagnosticStatus.WARN)
                       for n, v in out.items())
        # torque control takes over once the hold has settled; then a few diagnostics
        # periods with the check run at the measured sample period
        assert h.spin_until(lambda: drv.counters['commands_sent'] > 100, 20.0)
        assert h.spin_until(healthy, 10.0), levels()
        h.spin_for(3.0)
        assert healthy(), levels()
        assert rec.values('controller')[1].get('discrete_check') in ('ok', 'info')
    finally:
        h.close()


def _gripper_said(node):
    said = []
    node.create_subscription(DiagnosticStatus, 'gripper/status', said.append,
                             gripper_ros.QOS)
    return said


def _state(said) -> str:
    return {kv.key: kv.value for kv in said[-1].values}['state'] if said else ''


@pytest.mark.parametrize('blocked', [False, True], ids=['free', 'an object'])
def test_the_gripper_over_the_link_arrives_or_stalls_and_is_in_joint_states(link, blocked):
    """``ros2 topic pub -1 /gripper/command std_msgs/msg/Float64 "{data: 1.2}"`` to the
    driver: the board moves the gripper (1 rad/s); joint_states carries gripper_joint as
    of each STATUS (1 Hz), and gripper/status says moving, then arrived within
    gripper_tolerance; with an object in the jaws at 0.5 rad, stalled there."""
    h, mock, drv = link
    if blocked:
        mock.set_parameters([Parameter('gripper_object_at', value=0.5)])
    operator = h.node('operator')
    rec = Recorder(operator)
    said = _gripper_said(operator)
    pub = operator.create_publisher(Float64, 'gripper/command', QOS)
    assert h.spin_until(lambda: rec.js and 'gripper_joint' in rec.js[-1].name, 10.0)
    assert h.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    pub.publish(Float64(data=1.2))
    assert h.spin_until(lambda: _state(said) == 'moving', 5.0)
    want = 'stalled' if blocked else 'arrived'
    assert h.spin_until(lambda: _state(said) == want, 10.0), [s.message for s in said]
    final = float({kv.key: kv.value for kv in said[-1].values}['position'])
    assert final == pytest.approx(0.5 if blocked else 1.2, abs=0.02)
    assert said[-1].level == (DiagnosticStatus.WARN if blocked else DiagnosticStatus.OK)
    # joint_states carry it from that STATUS on (the recorder may be some samples behind)
    assert h.spin_until(lambda: abs(rec.js[-1].position[2] - final) < 1e-3, 3.0)
    msg = rec.js[-1]
    assert list(msg.name) == ['joint1', 'joint2', 'gripper_joint']
    assert math.isnan(msg.velocity[2]) and len(msg.position) == 3
    # The arm's own joints are untouched by it: the controller reads them by name.
    bad = operator.create_publisher(Float64, 'gripper/command', QOS)
    bad.publish(Float64(data=5.0))  # beyond gripper_closed: refused by the driver
    h.spin_for(0.5)
    assert _state(said) == want and drv.host.rejects.counts.get('gripper_range') == 1


def test_the_mock_on_topics_moves_its_gripper_and_says_where(domain_id):
    """The mock standing in for the driver on topics: the same gripper/command, the
    gripper_joint in its 1 kHz joint_states, and gripper/status."""
    h = Harness(domain_id)
    try:
        h.add(MockHardwareNode, {'waves_enabled': False})
        operator = h.node('operator')
        said = _gripper_said(operator)
        states = []
        operator.create_subscription(JointState, 'joint_states', states.append, QOS)
        pub = operator.create_publisher(Float64, 'gripper/command', QOS)
        assert h.spin_until(lambda: pub.get_subscription_count() > 0 and states, 10.0)
        assert states[-1].name[-1] == 'gripper_joint'
        pub.publish(Float64(data=0.8))
        assert h.spin_until(lambda: _state(said) == 'arrived', 10.0), [s.message for s in said]
        at = float({kv.key: kv.value for kv in said[-1].values}['position'])
        assert abs(at - 0.8) <= 0.02 + 1e-9  # within gripper_tolerance
        assert [_state([s]) for s in said][0] == 'moving'
        # it goes on to the target itself (the status says when it came within tolerance)
        assert h.spin_until(lambda: abs(states[-1].position[-1] - 0.8) < 1e-9, 5.0)
    finally:
        h.close()
