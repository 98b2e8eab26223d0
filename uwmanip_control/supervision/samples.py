"""Validated inputs of the controller: a feedback sample and a reference point.  Pure.

Each ``parse`` takes the fields of a message as plain sequences, maps them to the node's
joint order and checks them; a bad message raises ``Rejected`` with its reason.
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

from uwmanip_control.core.hardware import (MAX_CLOCK_SKEW_S, MAX_EFFORT_NM, MAX_POSITION_RAD,
                                           MAX_SPEED_RAD_S)
from uwmanip_control.core.rejects import Rejected


MAX_SAMPLE_VELOCITY = 2.0 * MAX_SPEED_RAD_S  # [rad/s] beyond twice the actuators' speed


def _finite(xs: Sequence[float]) -> bool:
    return all(math.isfinite(x) for x in xs)


def ahead_of_clock(stamp: float, clock_now: float) -> bool:
    """Return True for a stamp [s] further ahead of the clock than two clocks may differ.

    The one rule for a feedback sample and a reference point: more than
    ``MAX_CLOCK_SKEW_S`` past ``clock_now`` [s] (the node's clock) is refused.
    """
    return stamp > clock_now + MAX_CLOCK_SKEW_S


@dataclass(frozen=True)
class JointSample:
    """One feedback sample in the node's joint order.

    stamp [s] (the JointState's header stamp), q [rad] (0 = hanging down), qd [rad/s],
    effort [N m] (the torque the arm applied; None when the message carries none or a
    non-finite one).
    """

    stamp: float
    q: List[float]
    qd: List[float]
    effort: Optional[List[float]]
    effort_refused: bool = False  # the message carried an effort, NaN/Inf or implausible

    @classmethod
    def parse(cls, idx: Sequence[int], n_names: int, position: Sequence[float],
              velocity: Sequence[float], effort: Sequence[float], stamp: float
              ) -> 'JointSample':
        """From a JointState's arrays, ``idx`` the position of each of our joints."""
        if len(position) != n_names or len(velocity) != n_names or \
                len(effort) not in (0, n_names):
            raise Rejected('wrong_length', f'{n_names} names, {len(position)} positions, '
                           f'{len(velocity)} velocities, {len(effort)} efforts')
        q = [position[i] for i in idx]
        qd = [velocity[i] for i in idx]
        if not (_finite(q) and _finite(qd)):
            raise Rejected('non_finite', 'NaN or Inf in position or velocity')
        if any(abs(x) > MAX_POSITION_RAD for x in q) or \
                any(abs(x) > MAX_SAMPLE_VELOCITY for x in qd):
            raise Rejected('implausible_state', f'position beyond {MAX_POSITION_RAD:.4g} rad or '
                           f'velocity beyond {MAX_SAMPLE_VELOCITY:.4g} rad/s')
        eff = [effort[i] for i in idx] if len(effort) else None
        refused = eff is not None and not (_finite(eff) and
                                           all(abs(x) <= MAX_EFFORT_NM for x in eff))
        return cls(stamp, q, qd, None if refused else eff, refused)


@dataclass(frozen=True)
class ReferencePoint:
    """A reference point in the node's joint order.

    p [rad], v [rad/s], a [rad/s^2] at ``stamp`` [s]; ``ahead``: it arrived before its time
    (a stream published ahead needs no extrapolation past its last point).
    """

    stamp: float
    p: List[float]
    v: List[float]
    a: List[float]
    ahead: bool = False

    @classmethod
    def parse(cls, idx: Sequence[int], n_names: int, positions: Sequence[float],
              velocities: Sequence[float], accelerations: Sequence[float], stamp: float,
              ahead: bool = False) -> 'ReferencePoint':
        """From a JointTrajectoryPoint's arrays; missing velocities or accelerations = 0."""
        if len(positions) != n_names or len(velocities) not in (0, n_names) or \
                len(accelerations) not in (0, n_names):
            raise Rejected('reference_length', f'{n_names} names, {len(positions)} '
                           f'positions, {len(velocities)} velocities, '
                           f'{len(accelerations)} accelerations')
        p = [positions[i] for i in idx]
        v = [velocities[i] for i in idx] if len(velocities) else [0.0] * len(idx)
        a = [accelerations[i] for i in idx] if len(accelerations) else [0.0] * len(idx)
        if not (_finite(p) and _finite(v) and _finite(a)):
            raise Rejected('reference_non_finite', 'NaN or Inf in the reference')
        return cls(stamp, p, v, a, ahead)
