"""Reference trajectories for n joints: sine (Eq. 21), quintic setpoint move, hold.  Pure.

Every profile gives position [rad], velocity [rad/s] and acceleration [rad/s^2] per joint as
a function of the time t [s] passed in.  ``ReferenceGenerator.switch`` changes the profile
at time t without a jump: the difference between old and new reference (position, velocity
and acceleration) is carried as a quadratic and faded out by a quintic smoothstep over
``blend_time``, so position, velocity and acceleration are all continuous.
"""

from dataclasses import dataclass
import enum
import math
from typing import Callable, List, Sequence, Tuple

from uwmanip_control.core.validation import in_range, ParameterError, per_joint

Point = Tuple[List[float], List[float], List[float]]  # positions, velocities, accelerations


def smoothstep(x: float) -> Tuple[float, float, float]:
    """Return the quintic S(x) = 10x^3 - 15x^4 + 6x^5, rest to rest on [0, 1], with S', S''.

    Every smooth blend, move and stop of a reference is built on it.
    """
    return (x * x * x * (10.0 - 15.0 * x + 6.0 * x * x), 30.0 * x * x * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


# The smoothstep's peaks: |S'| <= 15/8 (at x = 1/2), |S''| <= 10/sqrt(3) (at x = (3 - sqrt 3)/6).
SMOOTHSTEP_PEAK_SPEED = 15.0 / 8.0
SMOOTHSTEP_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


def rest_to_rest_duration(start: Sequence[float], target: Sequence[float],
                          speeds: Sequence[float], accelerations: Sequence[float]) -> float:
    """Return the shortest duration [s] of a quintic move from ``start`` to ``target``.

    Positions [rad]; no joint faster than ``speeds`` [rad/s] or accelerating more than
    ``accelerations`` [rad/s^2] (``smoothstep``'s peaks); the slowest joint's duration, so
    all joints arrive together.
    """
    duration = 0.0
    for p0, p1, v, a in zip(start, target, speeds, accelerations):
        d = abs(p1 - p0)
        duration = max(duration, SMOOTHSTEP_PEAK_SPEED * d / v,
                       math.sqrt(SMOOTHSTEP_PEAK_ACCELERATION * d / a))
    return duration


def smoothstep_integral(x: float) -> float:
    """Return the integral of ``smoothstep`` from 0 to x: x^4 (5/2 - 3x + x^2)."""
    return x ** 4 * (2.5 - 3.0 * x + x * x)


def previewed(at: Callable[[float], Point], t: float, leads: Sequence[float]) -> Point:
    """Return the point whose joint i is joint i of ``at(t + leads[i])`` [s], each time once.

    The reference the law gets at a sample of time t (``sliding_mode.law_leads``: the
    latency compensation and the preview), in the controller and every study engine alike.
    """
    points = {lead: at(t + lead) for lead in set(leads)}
    p, v, a = ([points[lead][part][i] for i, lead in enumerate(leads)] for part in range(3))
    return p, v, a


class StartFrom(str, enum.Enum):
    """Where the trajectory node's reference begins, by its parameter value."""

    PROFILE = 'profile'  # the profile's own value at t = 0
    REFERENCE = 'reference'  # the reference the controller holds, blended into the profile


class ProfileKind(str, enum.Enum):
    """Reference profiles, by their parameter value."""

    SINE = 'sine'
    SETPOINT = 'setpoint'
    HOLD = 'hold'
    TRAJECTORY = 'trajectory'  # the latest waypoint trajectory; holds where it ends
    JOG = 'jog'  # moved at the velocity jogged; at rest when the jog stops

    @staticmethod
    def parse(value: str) -> 'ProfileKind':
        try:
            return ProfileKind(value)
        except ValueError:
            raise ParameterError('profile', value, 'one of ' + ', '.join(
                k.value for k in ProfileKind)) from None


@dataclass(frozen=True)
class SineProfile:
    """q_i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i).

    amplitude [rad], frequency: angular frequency [rad/s], phase [rad], offset [rad].
    The default is Eq. 21: q_r1 = 0.6 sin(t - 10), q_r2 = 0.2 sin(t - 10).
    """

    amplitude: Tuple[float, ...] = (0.6, 0.2)
    frequency: Tuple[float, ...] = (1.0, 1.0)
    phase: Tuple[float, ...] = (-10.0, -10.0)
    offset: Tuple[float, ...] = (0.0, 0.0)

    def sample(self, t: float) -> Point:
        p, v, a = [], [], []
        for amp, w, ph, off in zip(self.amplitude, self.frequency, self.phase, self.offset):
            pi, vi, ai = sine_joint(amp, w, ph, off, t)
            p.append(pi)
            v.append(vi)
            a.append(ai)
        return p, v, a


def sine_joint(amplitude: float, frequency: float, phase: float, offset: float,
               t: float) -> Tuple[float, float, float]:
    """One joint of ``SineProfile`` at t [s]: position [rad], velocity, acceleration.

    Plain Python on floats, so the study's engine compiles the same source.
    """
    x = frequency * t + phase
    sx = math.sin(x)
    cx = math.cos(x)
    return (offset + amplitude * sx, amplitude * frequency * cx,
            -amplitude * frequency * frequency * sx)


@dataclass(frozen=True)
class QuinticMove:
    """Rest-to-rest quintic from ``start`` to ``target`` [rad] over ``duration`` [s] from t0."""

    start: Tuple[float, ...]
    target: Tuple[float, ...]
    duration: float
    t0: float

    def sample(self, t: float) -> Point:
        T = self.duration
        x = min(max((t - self.t0) / T, 0.0), 1.0) if T > 0.0 else 1.0
        inside = 0.0 < x < 1.0
        sh, dsh, ddsh = smoothstep(x)
        dsh = dsh / T if inside else 0.0
        ddsh = ddsh / (T * T) if inside else 0.0
        p, v, a = [], [], []
        for q0, q1 in zip(self.start, self.target):
            d = q1 - q0
            p.append(q0 + d * sh)
            v.append(d * dsh)
            a.append(d * ddsh)
        return p, v, a


@dataclass(frozen=True)
class HoldProfile:
    """Constant position [rad], zero velocity and acceleration."""

    position: Tuple[float, ...]

    def sample(self, t: float) -> Point:
        n = len(self.position)
        return list(self.position), [0.0] * n, [0.0] * n


def _smooth_fade(x: float) -> Tuple[float, float, float]:
    """Return w = 1 - smoothstep(x) and its first two derivatives in x, for x in [0, 1]."""
    s, ds, dds = smoothstep(x)
    return 1.0 - s, -ds, -dds


class ReferenceGenerator:
    """Holds the active profile and blends profile changes."""

    def __init__(self, profile, blend_time: float = 1.0) -> None:
        self.profile = profile
        self.blend_time = in_range('blend_time', blend_time, 0.0, 3600.0)
        self._t_switch = 0.0
        self._delta: Point = ([], [], [])

    def sample(self, t: float) -> Point:
        p, v, a = self.profile.sample(t)
        dp, dv, da = self._delta
        if dp:  # (no state changes here: a look ahead must not end a blend early)
            T = self.blend_time
            tau = t - self._t_switch
            if 0.0 <= tau < T:
                w, dw, ddw = _smooth_fade(tau / T)
                dw /= T
                ddw /= T * T
                for i in range(len(p)):
                    P = dp[i] + dv[i] * tau + 0.5 * da[i] * tau * tau
                    dP = dv[i] + da[i] * tau
                    p[i] += P * w
                    v[i] += dP * w + P * dw
                    a[i] += da[i] * w + 2.0 * dP * dw + P * ddw
        return p, v, a

    def begin_from(self, t: float, point: Point) -> None:
        """Start at time t [s] from ``point`` (p, v, a) and blend into the profile.

        The difference to the profile is faded out over ``blend_time`` as in ``switch``, so a
        node started next to a running reference joins it with no step.
        """
        new = self.profile.sample(t)
        if any(len(point[k]) != len(new[0]) for k in range(3)):
            raise ParameterError('joints', len(point[0]), f'{len(new[0])} joints in every point')
        self._t_switch = t
        self._delta = tuple([float(o) - n for o, n in zip(point[k], new[k])] for k in range(3))

    def switch(self, t: float, profile) -> None:
        """Make ``profile`` active from time t [s] with a continuous reference."""
        old = self.sample(t)
        self.profile = profile
        new = profile.sample(t)
        if len(new[0]) != len(old[0]):
            raise ParameterError('joints', len(new[0]), f'{len(old[0])} joints in every profile')
        self._t_switch = t
        self._delta = tuple([o - n for o, n in zip(old[k], new[k])] for k in range(3))


def sine_from(n: int, amplitude, frequency, phase, offset) -> SineProfile:
    """Validate a sine profile (scalars broadcast)."""
    return SineProfile(per_joint('amplitude', amplitude, n, 0.0, 2.0 * math.pi),
                       per_joint('frequency', frequency, n, 0.0, 100.0),
                       per_joint('phase', phase, n, -1e6, 1e6),
                       per_joint('offset', offset, n, -2.0 * math.pi, 2.0 * math.pi))


def setpoint_from(start: Sequence[float], target, duration: float, t0: float) -> QuinticMove:
    """Validate a quintic move."""
    n = len(start)
    return QuinticMove(tuple(float(x) for x in start),
                       per_joint('target', target, n, -2.0 * math.pi, 2.0 * math.pi),
                       in_range('move_duration', duration, 0.0, 3600.0), float(t0))
