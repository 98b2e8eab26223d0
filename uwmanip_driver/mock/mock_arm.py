"""The mock arm as the servo controllers present it: plant, command timeout, hold.  Pure.

Used by ``mock_hardware`` in both its topic mode and its serial (firmware) mode.  Time t [s]
is always an argument: the caller decides whether it is wall or simulated time.
"""

from dataclasses import dataclass, field
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import hardware
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.joint_limits import pairs
from uwmanip_control.core.validation import ParameterError
from uwmanip_driver.mock.plant import ArmParameters, quantise, Uncertainty, UnderwaterArm
from uwmanip_driver.mock.servo_hold import HoldGains, PositionHold
from uwmanip_driver.mock.waves import (Spectrum, SwayField, SwayParameters, WaveField,
                                       WaveParameters)


STOP_STIFFNESS = 2000.0  # [N m/rad] the mechanical hard stops' contact spring
STOP_DAMPING = 50.0  # [N m s/rad] and its damper
HARD_STOPS = tuple(pairs(description().hard_stops))  # [rad] (lower, upper) per joint


def stop_torque(q: Sequence[float], qd: Sequence[float]) -> List[float]:
    """Torque [N m] of the hard stops: a spring-damper while a joint is past its stop."""
    out = []
    for (lo, hi), qi, qdi in zip(HARD_STOPS, q, qd):
        d = qi - hi if qi > hi else (qi - lo if qi < lo else 0.0)
        out.append(-STOP_STIFFNESS * d - STOP_DAMPING * qdi if d else 0.0)
    return out


@dataclass
class MockSettings:
    """Everything the mock arm can be told; validated by ``validate``."""

    initial_positions: Tuple[float, float] = (0.01, 0.01)  # [rad]
    torque_limits: Tuple[float, float] = hardware.PEAK_TORQUE_NM  # [N m]
    waves: Optional[WaveParameters] = field(default_factory=WaveParameters)
    sway: Optional[SwayParameters] = None  # the vehicle's sway (base motion); None: fixed
    uncertainty: Uncertainty = field(default_factory=Uncertainty.paper)
    command_timeout: float = 0.1  # [s]
    position_noise: float = 0.0  # std [rad]
    velocity_noise: float = 0.0  # std [rad/s]
    quantise_encoder: bool = False  # 800,000 counts/rev
    noise_seed: int = 0
    hold: HoldGains = field(default_factory=HoldGains)
    start_enabled: bool = True

    def validate(self) -> None:
        for name in ('command_timeout',):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ParameterError(name, v, '> 0 s')
        for name in ('position_noise', 'velocity_noise'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(name, v, '>= 0')
        if len(self.initial_positions) != 2 or not all(
                math.isfinite(x) for x in self.initial_positions):
            raise ParameterError('initial_positions', list(self.initial_positions),
                                 '2 finite angles [rad]')
        for g in ('kp', 'kd', 'ki'):
            v = getattr(self.hold, g)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(f'hold_{g}', v, '>= 0')
        if self.waves is not None:
            self.waves.validate()
        if self.sway is not None:
            self.sway.validate()
        ArmParameters(torque_limits=tuple(self.torque_limits),
                      uncertainty=self.uncertainty).validate()


class MockArm:
    """Plant plus the servo-side behaviour: torque mode, command timeout, hold, faults."""

    def __init__(self, settings: MockSettings, dt: float) -> None:
        settings.validate()
        self.dt = dt
        self.settings = settings
        self._build()
        self.reset()

    def _build(self) -> None:
        s = self.settings
        waves = WaveField(s.waves, grid_step=self.dt / 2.0) if s.waves is not None else None
        sway = SwayField(s.sway, grid_step=self.dt / 2.0) if s.sway is not None else None
        self.arm = UnderwaterArm(ArmParameters(torque_limits=tuple(s.torque_limits),
                                               uncertainty=s.uncertainty), waves, sway)
        self.hold = PositionHold(s.torque_limits, s.hold)
        self._rng = np.random.default_rng(s.noise_seed)

    def reconfigure(self, settings: MockSettings) -> None:
        """Take new settings; the arm keeps its state."""
        settings.validate()
        self.settings = settings
        targets, integrals = list(self.hold.targets), list(self.hold.integrals)
        self._build()
        self.hold.targets, self.hold.integrals = targets, integrals

    def reset(self) -> None:
        """Back to the initial state, at rest, servos as at power-up."""
        q0 = self.settings.initial_positions
        self.state = (float(q0[0]), float(q0[1]), 0.0, 0.0)
        self.command_tau: Optional[List[float]] = None
        self.command_time = -math.inf
        self.applied = [0.0, 0.0]
        self.hold.release()
        first = ServoMode.TORQUE if self.settings.start_enabled else ServoMode.DISABLED
        self.modes: List[ServoMode] = [first, first]  # per channel
        self.faults = [0, 0]
        self.timeouts = 0
        self.saturations = 0
        self.speed_limited = 0  # steps the drives capped a joint at the actuators' speed
        self.stop_contacts = 0  # steps a joint was against a mechanical hard stop
        self.commands = 0

    @property
    def mode(self) -> ServoMode:
        """The arm's mode: the channels' when they agree, else the most restrictive."""
        if self.modes[0] == self.modes[1]:
            return self.modes[0]
        for m in (ServoMode.FAULT, ServoMode.HOLD, ServoMode.DISABLED):
            if m in self.modes:
                return m
        return ServoMode.TORQUE

    @mode.setter
    def mode(self, value: ServoMode) -> None:
        self.modes = [ServoMode(value)] * len(self.modes)

    def command(self, tau: Sequence[float], t: float, keep_hold: Sequence[int] = ()) -> None:
        """Take a torque command [N m] received at time t [s].

        Channels holding position return to torque mode, except those in ``keep_hold``;
        disabled or faulted ones ignore it.
        """
        self.command_tau = [float(x) for x in tau]
        self.command_time = t
        self.commands += 1
        for i, m in enumerate(self.modes):
            if m is ServoMode.HOLD and i not in keep_hold:
                self.hold.release([i])  # commands are back: torque mode again
                self.modes[i] = ServoMode.TORQUE

    def enter_hold(self, reason_timeout: bool = False,
                   channels: Optional[Sequence[int]] = None) -> None:
        """Safe state: latch the current position of each enabled channel and hold it."""
        chosen = [i for i in (range(len(self.modes)) if channels is None else channels)
                  if self.modes[i] is not ServoMode.DISABLED]
        if not chosen:
            return
        self.hold.engage(self.state[:2], self.applied, chosen)
        if reason_timeout:
            self.timeouts += 1
        if channels is None:
            self.command_tau = None
        for i in chosen:
            if self.modes[i] is not ServoMode.FAULT:
                self.modes[i] = ServoMode.HOLD

    def set_enabled(self, enabled: bool) -> None:
        self.set_channels([enabled] * len(self.modes))

    def set_channels(self, enabled: Sequence[bool]) -> None:
        """Enable (a disabled channel starts holding where it is) or disable each channel.

        An enabled channel that is enabled again keeps its mode.
        """
        for i, on in enumerate(enabled):
            if on and self.modes[i] is ServoMode.DISABLED:
                self.modes[i] = ServoMode.HOLD
                self.hold.engage(self.state[:2], [0.0, 0.0], [i])
            elif not on:
                self.modes[i] = ServoMode.DISABLED
                self.hold.release([i])
        if all(m is ServoMode.DISABLED for m in self.modes):
            self.command_tau = None

    def torque_now(self, t: float) -> List[float]:
        """Return the torque [N m] each servo applies from t: command, hold or nothing."""
        if ServoMode.TORQUE in self.modes:
            timed_out = self.command_tau is None or \
                t - self.command_time > self.settings.command_timeout
            if timed_out and (self.command_tau is not None or self.commands):
                self.enter_hold(reason_timeout=True,
                                channels=[i for i, m in enumerate(self.modes)
                                          if m is ServoMode.TORQUE])
        q = self.state
        hold = self.hold.torque(q[:2], q[2:], self.dt)
        out = []
        for i, m in enumerate(self.modes):
            if m is ServoMode.DISABLED:
                out.append(0.0)
            elif m is ServoMode.TORQUE:
                out.append(self.command_tau[i] if self.command_tau is not None else 0.0)
            else:
                out.append(hold[i])
        return out

    def step(self, t: float) -> None:
        """Advance one dt from time t [s].

        The drives cap each joint at the actuators' speed, and the mechanical hard stops
        (``HARD_STOPS``, beyond the URDF limits) push back as a stiff spring-damper.
        """
        tau = self.torque_now(t)
        sat = self.arm.saturate(tau)
        if sat[0] != tau[0] or sat[1] != tau[1]:
            self.saturations += 1
        self.applied = list(sat)
        contact = stop_torque(self.state[:2], self.state[2:])
        if any(contact):
            self.stop_contacts += 1
        drive = [sat[0] + contact[0], sat[1] + contact[1]]
        q1, q2, v1, v2 = self.arm.step(t, self.state, drive, self.dt)
        vmax = hardware.MAX_SPEED_RAD_S
        if abs(v1) > vmax or abs(v2) > vmax:
            self.speed_limited += 1
            v1, v2 = (max(-vmax, min(vmax, v)) for v in (v1, v2))
        self.state = (q1, q2, v1, v2)
        if not all(math.isfinite(x) for x in self.state):
            raise FloatingPointError(f'mock arm diverged at t={t:.3f} s')

    def measure(self) -> Tuple[List[float], List[float], List[float]]:
        """Measured position [rad], velocity [rad/s] and applied torque [N m]."""
        q = [self.state[0], self.state[1]]
        qd = [self.state[2], self.state[3]]
        s = self.settings
        if s.position_noise > 0.0:
            q = [x + float(self._rng.normal(0.0, s.position_noise)) for x in q]
        if s.velocity_noise > 0.0:
            qd = [x + float(self._rng.normal(0.0, s.velocity_noise)) for x in qd]
        if s.quantise_encoder:
            q = [quantise(x, hardware.COUNTS_PER_REV) for x in q]
        return q, qd, list(self.applied)


def wave_parameters(enabled: bool, hs: float, tp: float, depth: float, bands: int, seed: int,
                    spectrum: str) -> Optional[WaveParameters]:
    """Build the wave parameters from flat node parameters (None when disabled)."""
    if not enabled:
        return None
    try:
        spec = Spectrum(spectrum)
    except ValueError:
        raise ParameterError('wave_spectrum', spectrum, 'jonswap or pm') from None
    wp = WaveParameters(hs=hs, tp=tp, depth=depth, n_bands=bands, seed=seed, spectrum=spec)
    wp.validate()
    return wp


def sway_parameters(amplitude: float, frequency: float) -> Optional[SwayParameters]:
    """Build the sway from flat node parameters: amplitude [m], frequency [Hz]; None at 0 m."""
    if not (math.isfinite(frequency) and frequency > 0.0):
        raise ParameterError('sway_frequency', frequency, '> 0 Hz')
    if amplitude == 0.0:
        return None
    sp = SwayParameters(amplitude=amplitude, period=1.0 / frequency)
    sp.validate()
    return sp
