"""Transport backoff and reconnect, firmware logic, applied-torque reconstruction."""

import threading
import time

import pytest
import serial

from uwmanip_control.core.hardware import ServoMode
from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.serial_transport import Backoff, SerialTransport, stable_name
from uwmanip_driver.mock.firmware import FIRMWARE_VERSION, ServoFirmware
from uwmanip_driver.mock.mock_arm import MockArm, MockSettings


def test_backoff_doubles_up_to_the_cap_and_resets():
    b = Backoff(0.1, 0.5)
    assert [b.next_delay() for _ in range(5)] == pytest.approx([0.1, 0.2, 0.4, 0.5, 0.5])
    b.reset()
    assert b.next_delay() == 0.1
    with pytest.raises(ValueError):
        Backoff(1.0, 0.5)


class FlakyPort:
    """Fails to open ``fails`` times, then behaves like pyserial's loop:// port."""

    attempts = 0

    def __init__(self, fails):
        self.fails = fails

    def __call__(self, port, baud, **kw):
        FlakyPort.attempts += 1
        assert kw['exclusive'] is True and kw['timeout'] > 0 and kw['write_timeout'] > 0
        if FlakyPort.attempts <= self.fails:
            raise serial.SerialException(f'could not open port {port}')
        return serial.serial_for_url('loop://', baud, timeout=kw['timeout'])


def test_transport_reconnects_with_backoff_and_no_busy_loop():
    FlakyPort.attempts = 0
    t = SerialTransport('/dev/ttyUSB9', 9600, backoff=Backoff(0.05, 0.2),
                        opener=FlakyPort(fails=3))
    stop = threading.Event()
    t0 = time.monotonic()
    while not t.connected:
        t.reconnect_wait(stop)
    waited = time.monotonic() - t0
    assert FlakyPort.attempts == 4 and t.reconnects == 1
    assert waited >= 0.05 + 0.1 + 0.2  # slept the backoff, did not spin
    assert t.write(b'\xa5abc') and t.read() == b'\xa5abc'


def test_a_lost_device_is_noticed_and_not_raised():
    class Unplugged:
        in_waiting = 1

        def read(self, n):
            raise serial.SerialException('device reports readiness to read but returned no '
                                         'data (device disconnected or multiple access on '
                                         'port?)')

        def write(self, data):
            raise serial.SerialException('write failed')

        def close(self):
            pass
    events = []
    t = SerialTransport('/dev/x', 9600, opener=lambda *a, **k: Unplugged(),
                        on_state=lambda up, text: events.append((up, text)))
    assert t.connect()
    assert t.read() == b'' and not t.connected
    assert events[-1][0] is False and 'returned no data' in events[-1][1]
    assert t.write(b'x') is False


def firmware(**kw):
    arm = MockArm(MockSettings(waves=None, command_timeout=0.1), 0.001)
    return ServoFirmware(arm, **kw), arm


def enabled_firmware(**kw):
    fw, arm = firmware(**kw)
    fw.receive(p.encode(p.FrameType.ENABLE, 0, p.Enable(0b111)), 0.0)
    return fw, arm


def test_firmware_powers_up_disabled_with_no_ack():
    fw, arm = firmware()
    assert arm.mode is ServoMode.DISABLED
    st = fw.sample(0.0)
    assert st.applied_fraction is None and st.modes == (ServoMode.DISABLED,) * 2
    fw.receive(p.encode(p.FrameType.COMMAND, 0, p.Command((2.0, 1.0))), 0.0)
    assert arm.command_tau is None  # disabled channels ignore commands
    fw.receive(p.encode(p.FrameType.ENABLE, 0, p.Enable(0b001)), 0.0)  # per channel
    assert arm.modes == [ServoMode.HOLD, ServoMode.DISABLED]
    fw.receive(p.encode(p.FrameType.ENABLE, 1, p.Enable(0b001)), 0.0)  # again: no change
    assert arm.modes == [ServoMode.HOLD, ServoMode.DISABLED]
    fw.receive(p.encode(p.FrameType.COMMAND, 1, p.Command((2.0, 1.0))), 0.01)
    assert arm.modes == [ServoMode.TORQUE, ServoMode.DISABLED]
    assert fw.sample(0.02).applied_fraction is not None


def test_firmware_applies_commands_and_holds_on_timeout():
    fw, arm = enabled_firmware()
    fw.receive(p.encode(p.FrameType.COMMAND, 5, p.Command((2.0, 1.0))), 0.0)
    assert arm.command_tau == [2.0, 1.0] and arm.mode is ServoMode.TORQUE
    for k in range(300):
        fw.step(k * 0.001)
    assert arm.mode is ServoMode.HOLD and arm.timeouts == 1
    st = fw.sample(0.3)
    assert st.modes == (ServoMode.HOLD, ServoMode.HOLD) and not st.in_torque
    fw.receive(p.encode(p.FrameType.ENABLE, 0, p.Enable(0)), 0.3)
    assert arm.mode is ServoMode.DISABLED
    fw.receive(p.encode(p.FrameType.VERSION_REQUEST, 0), 0.3)
    (ver,) = p.StreamDecoder().feed(fw.next_frame(0.3))
    assert ver.payload == p.Version(p.PROTOCOL_VERSION, FIRMWARE_VERSION)


def test_estop_latches_until_release():
    fw, arm = enabled_firmware()
    fw.receive(p.encode(p.FrameType.COMMAND, 0, p.Command((2.0, 1.0))), 0.0)
    fw.receive(p.encode(p.FrameType.ESTOP, 0, p.Estop(p.EstopAction.HOLD)), 0.01)
    assert arm.mode is ServoMode.HOLD and fw.sample(0.02).estop
    fw.receive(p.encode(p.FrameType.COMMAND, 1, p.Command((2.0, 1.0))), 0.02)
    fw.receive(p.encode(p.FrameType.ENABLE, 1, p.Enable(0)), 0.02)
    assert arm.mode is ServoMode.HOLD  # both ignored while latched
    fw.receive(p.encode(p.FrameType.RELEASE, 0), 0.03)
    assert arm.mode is ServoMode.HOLD and not fw.sample(0.04).estop  # holds until commanded
    fw.receive(p.encode(p.FrameType.COMMAND, 2, p.Command((2.0, 1.0))), 0.04)
    assert arm.mode is ServoMode.TORQUE
    fw.receive(p.encode(p.FrameType.ESTOP, 1, p.Estop(p.EstopAction.DISABLE)), 0.05)
    assert arm.mode is ServoMode.DISABLED


def test_torque_pushing_past_a_position_limit_is_refused():
    fw, arm = enabled_firmware(position_limits=((-1.0, 0.005), (-2.0, 2.0)))
    fw.receive(p.encode(p.FrameType.COMMAND, 0, p.Command((5.0, 0.0))), 0.0)
    assert arm.modes == [ServoMode.HOLD, ServoMode.TORQUE]  # q1 = 0.01 > 0.005, pushed out
    st = fw.sample(0.01)
    assert st.limits == (True, False)
    (status,) = [f for f in p.StreamDecoder().feed(fw.next_frame(0.01))
                 if f.kind is p.FrameType.STATUS]
    assert status.payload.faults[0] & p.Fault.LIMIT_HIT
    fw.receive(p.encode(p.FrameType.COMMAND, 1, p.Command((-5.0, 0.0))), 0.02)
    assert arm.modes == [ServoMode.TORQUE, ServoMode.TORQUE]  # inward: allowed


def test_firmware_reports_the_share_of_the_interval_under_the_new_command():
    fw, arm = enabled_firmware()
    fw.receive(p.encode(p.FrameType.COMMAND, 1, p.Command((1.0, 1.0))), 0.0)
    fw.sample(0.0)
    fw.receive(p.encode(p.FrameType.COMMAND, 2, p.Command((3.0, 3.0))), 0.015)
    st = fw.sample(0.02)
    assert st.ack == 2 and st.applied_fraction == pytest.approx(0.25)
    # The host rebuilds the mean torque over the interval from its own commands.
    assert p.applied_torque(st, {1: [1.0, 1.0], 2: [3.0, 3.0]}) == pytest.approx([1.5, 1.5])
    held = p.State((0, 0), (0, 0), modes=(ServoMode.HOLD, ServoMode.HOLD))
    assert p.applied_torque(held, {}) is None


def test_firmware_counts_what_it_could_not_read():
    fw, _ = firmware()
    good = p.encode(p.FrameType.HEARTBEAT, 0)
    fw.receive(b'\x00\xff' + good[:-1] + b'\x00' + good, 0.0)
    assert fw.decoder.error_total >= 1 and fw.decoder.frames == 1


def test_a_port_is_named_by_its_stable_by_id_link(tmp_path):
    """``/dev/ttyUSB1`` is the arm whose by-id link points to it; a by-id path or a port
    without one is its own name (a pty, a device udev did not name)."""
    dev = tmp_path / 'dev'
    by_id = dev / 'serial' / 'by-id'
    by_id.mkdir(parents=True)
    for n in (0, 1):
        (dev / f'ttyUSB{n}').touch()
    (by_id / 'usb-FTDI_FT232R_A-if00-port0').symlink_to('../../ttyUSB1')
    (by_id / 'usb-FTDI_FT232R_B-if00-port0').symlink_to('../../ttyUSB0')
    assert stable_name(str(dev / 'ttyUSB1'), str(by_id)) == \
        str(by_id / 'usb-FTDI_FT232R_A-if00-port0')
    assert stable_name(str(dev / 'ttyUSB0'), str(by_id)) == \
        str(by_id / 'usb-FTDI_FT232R_B-if00-port0')
    named = str(by_id / 'usb-FTDI_FT232R_A-if00-port0')
    assert stable_name(named, str(by_id)) == named
    (dev / 'pts7').touch()
    assert stable_name(str(dev / 'pts7'), str(by_id)) == str(dev / 'pts7')
    assert stable_name('/dev/ttyS0', str(tmp_path / 'none')) == '/dev/ttyS0'
