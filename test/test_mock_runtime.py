"""The mock's runtime and its pty link, without ROS: one clock for every mode, commands at
the simulated time, and a serial_port path that is never destroyed."""

import os
import time

import numpy as np
import pytest

from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.params import defaults
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.validation import ParameterError
from uwmanip_driver.link import protocol as p
from uwmanip_driver.mock.mock_arm import MockArm, MockSettings
from uwmanip_driver.mock.pty_link import PtyLink, PtyPathError
from uwmanip_driver.mock.runtime import MockRuntime


def runtime(**kw) -> MockRuntime:
    return MockRuntime(MockArm(MockSettings(waves=None, **kw), 0.001))


def test_the_clock_is_steps_times_dt_and_commands_land_at_the_simulated_time():
    rt = runtime()
    for _ in range(10):
        rt.step()
    assert rt.steps == 10 and rt.sim_time == pytest.approx(0.010)
    rt.command([1.0, 0.5])
    assert rt.arm.command_time == pytest.approx(0.010)
    t, q, qd, eff = rt.measure()
    assert t == pytest.approx(0.010) and len(q) == len(qd) == 2


def test_the_arm_holds_on_the_runtime_clock_when_commands_stop():
    rt = runtime(command_timeout=0.05)
    rt.command([2.0, 1.0])
    for _ in range(40):
        rt.step()
    assert rt.arm.mode is ServoMode.TORQUE
    for _ in range(20):
        rt.step()
    assert rt.arm.mode is ServoMode.HOLD and rt.arm.timeouts == 1


def test_another_stepper_advances_the_same_clock():
    rt = runtime()
    seen = []
    rt.step(seen.append)
    rt.step(seen.append)
    assert seen == [0.0, pytest.approx(0.001)] and rt.steps == 2


def test_reset_puts_the_arm_back_and_the_clock_runs_on():
    rt = runtime(initial_positions=(0.3, 0.1))
    rt.command([5.0, 5.0])
    for _ in range(100):
        rt.step()
    rt.reset()
    _, q, _, _ = rt.measure()
    assert q == pytest.approx([0.3, 0.1]) and rt.steps == 100


def test_the_pty_link_refuses_a_path_that_is_not_a_pty_link(tmp_path):
    victim = tmp_path / 'precious'
    victim.write_text('keep me')
    with pytest.raises(PtyPathError, match='refusing'):
        PtyLink(runtime(), str(victim), 9600)
    assert victim.read_text() == 'keep me'
    other = tmp_path / 'link_elsewhere'
    os.symlink(str(victim), str(other))
    with pytest.raises(PtyPathError):
        PtyLink(runtime(), str(other), 9600)
    assert os.readlink(str(other)) == str(victim)


def test_the_pty_link_replaces_a_stale_pty_link_and_removes_only_its_own(tmp_path):
    path = str(tmp_path / 'uwarm')
    os.symlink('/dev/pts/999999', path)  # what a killed mock leaves behind
    link = PtyLink(runtime(), path, 9600)
    try:
        target = os.readlink(path)
        assert target.startswith('/dev/pts/') and target != '/dev/pts/999999'
    finally:
        link.stop()
    assert not os.path.lexists(path)
    # A link somebody else put there after ours is left alone.
    link = PtyLink(runtime(), path, 9600)
    os.unlink(path)
    os.symlink('/dev/pts/888888', path)
    link.stop()
    assert os.readlink(path) == '/dev/pts/888888'


def test_a_late_link_thread_catches_up_with_frames_one_frame_time_of_plant_apart(tmp_path):
    """Descheduled for 80 ms, the thread catches up back to back; the frames it sends then
    are each sampled one frame time of plant after the last, as a real board's are (on the
    wall clock one frame spanned the catch-up: the arm seemed to jump 0.5 rad, CI)."""
    path = str(tmp_path / 'uwarm')
    rt = runtime()
    link = PtyLink(rt, path, 9600)
    link._stop.set()
    link._thread.join()  # the test drives the ticks
    sampled = []
    next_frame = link.firmware.next_frame
    link.firmware.next_frame = lambda t: sampled.append(t) or next_frame(t)
    slave = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        wall, received = time.monotonic(), 0
        for tick in range(600):
            if 200 <= tick < 280:
                late = True  # the 80 missed ticks run at once
            else:
                wall += rt.dt
                late = False
            link._tick(wall, late)
            try:
                received += len(os.read(slave, 4096))
            except BlockingIOError:
                pass
    finally:
        os.close(slave)
        link.stop()
    frame = p.frame_time(p.FrameType.STATE, 9600)
    gaps = np.diff(sampled)
    assert len(sampled) > 20 and received > 20 * p.frame_bytes(p.FrameType.STATE)
    assert gaps.max() < frame + 2 * rt.dt and gaps[1:].min() > frame - 2 * rt.dt


def test_commands_resume_torque_mode_after_a_hold():
    rt = runtime(command_timeout=0.05)
    rt.command([2.0, 1.0])
    for _ in range(60):
        rt.step()
    assert rt.arm.mode is ServoMode.HOLD
    rt.command([2.0, 1.0])
    rt.step()
    assert rt.arm.mode is ServoMode.TORQUE and rt.arm.applied == [2.0, 1.0]


@pytest.mark.parametrize('tau,reason', [
    ([1.0], 'wrong_length'), ([1.0, 2.0, 3.0], 'wrong_length'),
    ([float('nan'), 0.0], 'non_finite'), ([0.0, float('inf')], 'non_finite')])
def test_bad_commands_are_refused_counted_and_change_nothing(tau, reason):
    rt = runtime()
    rt.command([1.0, 1.0])
    with pytest.raises(Rejected):
        rt.command(tau, now=0.0)
    assert rt.rejects.counts == {reason: 1} and rt.arm.command_tau == [1.0, 1.0]
    assert any(reason in text for _, text in rt.drain_log())


def test_the_commander_guard_reports_a_conflict_once_and_its_end():
    from uwmanip_control.core.commanders import CommanderGuard
    g = CommanderGuard()
    assert g.update(1, 0.0) is None and g.allows
    assert g.update(2, 0.1) == 'conflict' and not g.allows and '2 publishers' in g.reason
    assert g.update(3, 0.2) is None and not g.on_command()
    assert g.update(1, 0.3) == 'resolved' and g.on_command()
    assert g.update(0, 0.4) is None and g.conflicts == 1


def _run_guard(g, t0: float, seconds: float, states_hz: int, commanders, seqs):
    """Feed ``g`` ``seconds`` of traffic, updating every 0.1 s: each state sample answered
    by each of ``commanders`` (command rates per state sample, may be fractions, > 1 too),
    numbered by ``seqs`` (one counter per publisher); the events."""
    events = []
    due = [0.0] * len(commanders)
    for k in range(int(seconds * 10)):
        for _ in range(states_hz // 10):
            g.on_state()
            for i, per_state in enumerate(commanders):
                due[i] += per_state
                while due[i] >= 1.0:
                    due[i] -= 1.0
                    seqs[i] += 1
                    g.on_command(seqs[i])
        events.append(g.update(1, t0 + 0.1 * (k + 1)))
    return [e for e in events if e]


@pytest.mark.parametrize('per_state', [1.0, 100.0 / 53.0, 0.5])
def test_one_commander_at_any_steady_rate_is_no_conflict(per_state):
    """At the state rate (the controller), faster (ros2_control's manager at 100 Hz against
    the link's 53 Hz of states) and slower: one publisher's numbers only increase."""
    from uwmanip_control.core.commanders import CommanderGuard
    for rate in (50, 1000):  # about the serial link, the 1 kHz mock
        g = CommanderGuard()
        g.update(1, 0.0)
        assert _run_guard(g, 0.0, 5.0, rate, [per_state], [0]) == [] and g.allows
        assert g.command_rate_hz == pytest.approx(rate * per_state, rel=0.05)


@pytest.mark.parametrize('rate', [50, 1000])
def test_two_publishers_behind_one_graph_entry_are_a_second_commander(rate):
    """One publisher in the graph (the other not yet discovered) but two numbering their
    commands: conflict within the window, resolved after a whole window of one."""
    from uwmanip_control.core.commanders import CommanderGuard, WINDOW_S
    g = CommanderGuard()
    g.update(1, 0.0)
    seqs = [0, 1000]
    events = _run_guard(g, 0.0, 2.0, rate, [1.0, 1.0], seqs)
    assert events == ['conflict'] and not g.allows and 'interleave' in g.reason
    assert _run_guard(g, 2.0, 1.0, rate, [1.0, 1.0], seqs) == [] and not g.allows
    assert _run_guard(g, 3.0, 2 * WINDOW_S, rate, [1.0], seqs[:1]) == ['resolved']
    assert g.allows and g.conflicts == 1


def test_a_commander_that_restarts_or_catches_up_is_no_second_commander():
    """A restarted controller numbers from 1 again: one regression, no conflict; a lone
    controller that stalled and answers the samples it missed in a burst: none."""
    from uwmanip_control.core.commanders import CommanderGuard
    g = CommanderGuard()
    g.update(1, 0.0)
    assert _run_guard(g, 0.0, 2.0, 50, [1.0], [500]) == []
    assert _run_guard(g, 2.0, 2.0, 50, [1.0], [0]) == [] and g.allows  # restarted
    for k in range(91):  # 91 commands in one window after a stall
        g.on_command(1000 + k)
    assert g.update(1, 4.5) is None and g.allows


def test_a_pty_link_whose_plant_fails_reports_it(tmp_path):
    import threading
    rt = runtime()
    failed = threading.Event()
    reasons = []

    def on_failure(why):
        reasons.append(why)
        failed.set()

    def diverge(advance=None):
        raise FloatingPointError('mock arm diverged')
    link = PtyLink(rt, str(tmp_path / 'uwarm'), 9600, on_failure=on_failure)
    try:
        rt.step = diverge
        assert failed.wait(5.0)
        assert 'FloatingPointError' in reasons[0] and link.error == reasons[0]
    finally:
        link.stop()


def test_the_mock_arm_sways_with_the_vehicle_as_the_study_plant_does():
    """sway_amplitude / sway_frequency: the base's sway shakes a gravity-held arm at 1.5 Hz.

    Still water, a fixed base: the arm held by its gravity torque stays where it is.  With
    the Section 5 sway (2 cm at 1.5 Hz, 1.8 m/s^2 peak) it swings by tenths of a radian,
    forced at the sway's frequency beside its own near 1 Hz, and the mock's
    arm steps exactly as the study's plant with the same ``SwayField`` does.
    """
    from uwmanip_driver.mock import mock_params
    from uwmanip_driver.mock.plant import ArmParameters, UnderwaterArm
    from uwmanip_driver.mock.waves import SwayField
    values = defaults(mock_params.SPECS)
    values.update(waves_enabled=False, uncertainty=[0.0, 0.0, 0.0, 0.0],
                  initial_positions=[0.6, 0.4])
    fixed = mock_params.Settings(values).arm
    assert fixed.sway is None
    swaying = mock_params.Settings(dict(values, sway_amplitude=0.02)).arm
    assert swaying.sway.amplitude == 0.02 and abs(swaying.sway.period - 1.0 / 1.5) < 1e-15
    dt, steps = 0.001, 5000
    q = {}
    for name, settings in (('fixed', fixed), ('swaying', swaying)):
        arm = MockArm(settings, dt)
        hold = arm.arm.holding_torque(settings.initial_positions)
        trace = []
        for k in range(steps):
            arm.command(hold, k * dt)
            arm.step(k * dt)
            trace.append(arm.state[:2])
        q[name] = np.array(trace)
    assert np.max(np.abs(q['fixed'] - [0.6, 0.4])) < 1e-9
    swing = q['swaying'][1000:] - q['swaying'][1000:].mean(axis=0)
    assert np.all(np.ptp(swing, axis=0) > 1e-3), np.ptp(swing, axis=0)
    freqs = np.fft.rfftfreq(len(swing), dt)  # 0.25 Hz bins over the last 4 s
    for j in range(2):  # forced at 1.5 Hz; the other peak is the held arm's own swing
        spectrum = np.abs(np.fft.rfft(swing[:, j]))
        assert 1.5 in freqs[np.argsort(spectrum)[-2:]], (j, spectrum[:12])
    # the same plant the study integrates
    plant = UnderwaterArm(ArmParameters(uncertainty=swaying.uncertainty), None,
                          SwayField(swaying.sway, grid_step=dt / 2.0))
    state = (0.6, 0.4, 0.0, 0.0)
    hold = plant.holding_torque((0.6, 0.4))
    for k in range(200):
        state = plant.step(k * dt, state, hold, dt)
    assert np.allclose(state[:2], q['swaying'][199], atol=1e-12, rtol=0.0)


def test_a_sway_frequency_of_zero_is_refused():
    from uwmanip_driver.mock import mock_params
    with pytest.raises(ParameterError, match='sway_frequency'):
        mock_params.Settings(dict(defaults(mock_params.SPECS), sway_frequency=0.0))
