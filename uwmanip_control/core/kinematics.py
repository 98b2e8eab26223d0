"""Kinematics of the 2-link arm in its plane, from the URDF's link lengths.  Pure.

Conventions (as ``config/uwmanip.urdf`` and the plant): the arm moves in the x-z plane of its
base frame (``arm_base_link``: x forward, z up); both joints turn about -y; q = (0, 0) hangs
straight down; q1 = pi/2 points link 1 forward (+x).  The tool point is the gripper joint's
origin at the end of link 2:

    x = l1 sin q1 + l2 sin(q1 + q2)          z = -(l1 cos q1 + l2 cos(q1 + q2))

and the tool's pitch phi = q1 + q2 [rad], about -y, 0 when link 2 hangs down.  The elbow is
``POSITIVE`` when q2 > 0 (it bends the way q increases), ``NEGATIVE`` when q2 < 0; q2 = 0
(stretched) and q2 = pi (folded) are the singular poses, where both solutions meet.
"""

import enum
import math
from typing import NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core.arm_description import description


SINGULAR_EPS = 1e-9  # |sin q2| below which the pose is singular to rounding


class Tool(NamedTuple):
    """The tool point [m] in the arm's base frame and its pitch [rad] about -y."""

    x: float
    z: float
    pitch: float


class Elbow(str, enum.Enum):
    """Which of the two inverse solutions, by its parameter value."""

    POSITIVE = 'positive'  # q2 > 0
    NEGATIVE = 'negative'  # q2 < 0
    NEAREST = 'nearest'  # the one nearer the arm's current pose


class Unreachable(ValueError):
    """A tool point the arm cannot reach, or only outside its limits; the message says why."""


def base_frame() -> str:
    """Return the URDF's root link, the frame the tool's pose is given in."""
    return description().base_link


def lengths() -> Tuple[float, float]:
    """Return the links' lengths [m] from the URDF (joint1 to joint2, joint2 to the tool)."""
    return tuple(link.length for link in description().links)


def forward(q: Sequence[float], link_lengths: Optional[Sequence[float]] = None) -> Tool:
    """Return the tool's point and pitch at joint angles q [rad]."""
    l1, l2 = lengths() if link_lengths is None else link_lengths
    q12 = q[0] + q[1]
    return Tool(l1 * math.sin(q[0]) + l2 * math.sin(q12),
                -(l1 * math.cos(q[0]) + l2 * math.cos(q12)), q12)


def _wrap(angle: float) -> float:
    """Return the angle [rad] in (-pi, pi]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


def inverse(x: float, z: float, elbow: Elbow = Elbow.NEAREST,
            near: Optional[Sequence[float]] = None,
            link_lengths: Optional[Sequence[float]] = None,
            limits: Optional[Sequence[Tuple[float, float]]] = None) -> Tuple[float, float]:
    """Return the joint angles [rad] that put the tool point at (x, z) [m].

    ``elbow``: the solution wanted; NEAREST takes the one nearer ``near`` (the current q,
    required then).  ``limits``: (lower, upper) [rad] per joint the solution must be in.
    Raises ``Unreachable`` naming why: outside the annulus |l1 - l2| <= r <= l1 + l2, a
    point that is not finite, or a solution beyond the limits.
    """
    l1, l2 = lengths() if link_lengths is None else link_lengths
    if not (math.isfinite(x) and math.isfinite(z)):
        raise Unreachable(f'tool point ({x}, {z}) m is not finite')
    r2 = x * x + z * z
    r = math.sqrt(r2)
    if r > l1 + l2 + 1e-12 or r < abs(l1 - l2) - 1e-12:
        raise Unreachable(f'tool point ({x:.4g}, {z:.4g}) m is {r:.4g} m from the shoulder: '
                          f'out of reach ({abs(l1 - l2):.4g} to {l1 + l2:.4g} m)')
    c2 = min(1.0, max(-1.0, (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)))
    reach = math.atan2(x, -z)  # the direction of the point, from hanging down
    solutions = []
    for sign in (1.0, -1.0):
        q2 = sign * math.acos(c2)
        q1 = _wrap(reach - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2)))
        solutions.append((q1, q2))
    if elbow is Elbow.NEAREST:
        if near is None:
            raise ValueError('the nearest elbow needs the current joint angles')
        order = sorted(solutions, key=lambda s: abs(_wrap(s[0] - near[0])) +
                       abs(_wrap(s[1] - near[1])))
    else:
        order = solutions if elbow is Elbow.POSITIVE else solutions[::-1]
    q = order[0]
    if limits is not None:
        for i, (lo, hi) in enumerate(limits):
            if not lo <= q[i] <= hi:
                raise Unreachable(f'tool point ({x:.4g}, {z:.4g}) m needs joint{i + 1} at '
                                  f'{q[i]:.4g} rad, outside its limits [{lo:g}, {hi:g}] '
                                  f'({elbow.value} elbow)')
    return q


def jacobian(q: Sequence[float], link_lengths: Optional[Sequence[float]] = None
             ) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """Return d(x, z)/d(q1, q2) [m/rad] at q [rad]: rows x and z.

    Its determinant is l1 l2 sin q2, zero at the singular poses.
    """
    l1, l2 = lengths() if link_lengths is None else link_lengths
    q12 = q[0] + q[1]
    c1, s1, c12, s12 = math.cos(q[0]), math.sin(q[0]), math.cos(q12), math.sin(q12)
    return ((l1 * c1 + l2 * c12, l2 * c12), (l1 * s1 + l2 * s12, l2 * s12))


def joint_velocity(q: Sequence[float], vx: float, vz: float,
                   link_lengths: Optional[Sequence[float]] = None) -> Tuple[float, float]:
    """Return the joint velocities [rad/s] that move the tool point at (vx, vz) [m/s].

    From q [rad]; ValueError at a singular pose (|sin q2| < ``SINGULAR_EPS``), where none
    does.
    """
    (a, b), (c, d) = jacobian(q, link_lengths)
    det = a * d - b * c
    if abs(math.sin(q[1])) < SINGULAR_EPS:
        raise ValueError(f'singular pose q2 = {q[1]:.4g} rad: the tool cannot move so')
    return ((d * vx - b * vz) / det, (-c * vx + a * vz) / det)


def quaternion(pitch: float) -> Tuple[float, float, float, float]:
    """Return the tool's orientation (x, y, z, w) for a pitch [rad] about -y."""
    return (0.0, -math.sin(0.5 * pitch), 0.0, math.cos(0.5 * pitch))
