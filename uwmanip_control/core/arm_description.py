"""The arm described once: ``config/uwmanip.urdf``, parsed with the standard library.  Pure.

Every default that describes the arm comes from here: the plant's masses, joint inertias,
lengths and diameters (the mock), and the position, velocity and torque limits of every
node.  ``description()`` parses the shipped URDF once; ``parse(text)`` any URDF text of the
same structure (two revolute joints ``joint1``, ``joint2`` in a chain, then the gripper).
"""

from dataclasses import dataclass
import functools
import math
from typing import List, Tuple
import xml.etree.ElementTree as ET

from uwmanip_control.core.params_file import config_path

URDF_NAME = 'uwmanip.urdf'
ARM_JOINTS = ('joint1', 'joint2')
GRIPPER_JOINT = 'gripper_joint'
HARD_STOP_MARGIN = 0.15  # [rad] the mock's mechanical stops beyond the position limits


@dataclass(frozen=True)
class JointDescription:
    """One revolute joint: limits [rad], [rad/s], [N m]; the soft limits and their gains."""

    name: str
    lower: float
    upper: float
    velocity: float
    effort: float
    soft_lower: float
    soft_upper: float
    k_position: float  # [1/s]
    k_velocity: float  # [N m s/rad]


@dataclass(frozen=True)
class LinkDescription:
    """One link: mass [kg], inertia about its joint [kg m^2], length and diameter [m]."""

    name: str
    mass: float
    joint_inertia: float
    length: float
    diameter: float


@dataclass(frozen=True)
class ArmDescription:
    joints: Tuple[JointDescription, JointDescription]
    links: Tuple[LinkDescription, LinkDescription]
    gripper: JointDescription
    base_link: str = 'arm_base_link'  # the root link: the arm's own base frame

    @property
    def position_limits(self) -> List[float]:
        """[lower1, upper1, lower2, upper2] [rad]: the driver's and the firmware's limits."""
        return [x for j in self.joints for x in (j.lower, j.upper)]

    @property
    def soft_limits(self) -> List[float]:
        """[lower1, upper1, lower2, upper2] [rad]: the controller's and the reference's."""
        return [x for j in self.joints for x in (j.soft_lower, j.soft_upper)]

    @property
    def hard_stops(self) -> List[float]:
        """[lower1, upper1, lower2, upper2] [rad]: the mock's mechanical stops."""
        m = HARD_STOP_MARGIN
        return [x for j in self.joints for x in (j.lower - m, j.upper + m)]


def _float(el, attr: str, where: str) -> float:
    if el is None or el.get(attr) is None:
        raise ValueError(f'{URDF_NAME}: {where} needs {attr}')
    value = float(el.get(attr))
    if not math.isfinite(value):
        raise ValueError(f'{URDF_NAME}: {where} {attr}={value} is not finite')
    return value


def _joint(el) -> JointDescription:
    name = el.get('name')
    lim = el.find('limit')
    safety = el.find('safety_controller')
    lower, upper = _float(lim, 'lower', name), _float(lim, 'upper', name)
    soft = (_float(safety, 'soft_lower_limit', name), _float(safety, 'soft_upper_limit', name),
            _float(safety, 'k_position', name), _float(safety, 'k_velocity', name)) \
        if safety is not None else (lower, upper, 0.0, 0.0)
    if not lower <= soft[0] < soft[1] <= upper:
        raise ValueError(f'{URDF_NAME}: {name} needs lower <= soft_lower < soft_upper <= upper')
    return JointDescription(name, lower, upper, _float(lim, 'velocity', name),
                            _float(lim, 'effort', name), *soft)


def _link(el, length: float) -> LinkDescription:
    name = el.get('name')
    inertial = el.find('inertial')
    mass = _float(inertial.find('mass'), 'value', name)
    com = abs(float(inertial.find('origin').get('xyz').split()[2]))
    iyy = _float(inertial.find('inertia'), 'iyy', name)
    radius = _float(el.find('collision/geometry/cylinder'), 'radius', name)
    return LinkDescription(name, mass, iyy + mass * com * com, length, 2.0 * radius)


def _offset(joint_el) -> float:
    return abs(float(joint_el.find('origin').get('xyz').split()[2]))


def parse(text: str) -> ArmDescription:
    """Parse URDF text of the uwmanip arm; ValueError naming what is missing or wrong."""
    root = ET.fromstring(text)
    joints = {j.get('name'): j for j in root.findall('joint')}
    links = {link.get('name'): link for link in root.findall('link')}
    missing = [n for n in ARM_JOINTS + (GRIPPER_JOINT,) if n not in joints]
    if missing:
        raise ValueError(f'{URDF_NAME}: no joint {", ".join(missing)}')
    j1, j2, grip = (joints[n] for n in ARM_JOINTS + (GRIPPER_JOINT,))
    l1 = _link(links[j1.find('child').get('link')], _offset(j2))
    l2 = _link(links[j2.find('child').get('link')], _offset(grip))
    base = j1.find('parent').get('link')
    return ArmDescription((_joint(j1), _joint(j2)), (l1, l2), _joint(grip), base)


@dataclass(frozen=True)
class InertiaTerms:
    """Coefficients of the arm's total inertia M(q) [kg m^2], rigid body plus added mass.

    M11 = a1 + (a2 + a3 cos q2) cos q2, M12 = b1 + b2 cos q2, M22 = g22: the planar 2-link
    chain with each link's inertia about its joint, centres of mass at mid-length, and the
    added mass rho C_A pi D^2 / 4 per unit length on the normal motion of each link (strip
    theory).  The mock's plant scales these by its model error; the discrete-time check uses
    them as the operator's nominal arm.
    """

    a1: float
    a2: float
    a3: float
    b1: float
    b2: float
    g22: float

    def matrix(self, q2: float) -> Tuple[Tuple[float, float], Tuple[float, float]]:
        """M at elbow angle q2 [rad] (it does not depend on q1)."""
        c2 = math.cos(q2)
        m12 = self.b1 + self.b2 * c2
        return ((self.a1 + (self.a2 + self.a3 * c2) * c2, m12), (m12, self.g22))


def inertia_terms(links: Tuple[LinkDescription, LinkDescription], rho: float = 1000.0,
                  c_a: float = 1.0, rotor_inertias: Tuple[float, float] = (0.0, 0.0),
                  submerged: bool = True) -> InertiaTerms:
    """Nominal inertia coefficients of the two links in water of density rho [kg/m^3]."""
    m1, m2 = links[0].mass, links[1].mass
    l1, l2 = links[0].length, links[1].length
    lc1, lc2 = 0.5 * l1, 0.5 * l2
    i1c = links[0].joint_inertia - m1 * lc1 * lc1
    i2c = links[1].joint_inertia - m2 * lc2 * lc2
    wet = 1.0 if submerged else 0.0
    ma1, ma2 = (wet * rho * c_a * (math.pi * link.diameter * link.diameter / 4.0)
                for link in links)
    return InertiaTerms(
        a1=(i1c + m1 * lc1 ** 2 + i2c + m2 * (l1 ** 2 + lc2 ** 2) + rotor_inertias[0]
            + ma1 * l1 ** 3 / 3.0 + ma2 * l2 ** 3 / 3.0),
        a2=2.0 * m2 * l1 * lc2 + ma2 * l1 * l2 ** 2,
        a3=ma2 * l1 ** 2 * l2,
        b1=i2c + m2 * lc2 ** 2 + ma2 * l2 ** 3 / 3.0,
        b2=m2 * l1 * lc2 + ma2 * l1 * l2 ** 2 / 2.0,
        g22=i2c + m2 * lc2 ** 2 + ma2 * l2 ** 3 / 3.0 + rotor_inertias[1])


@functools.lru_cache(maxsize=1)
def description() -> ArmDescription:
    """Return the shipped arm (``config/uwmanip.urdf``), parsed once."""
    with open(config_path(URDF_NAME)) as f:
        return parse(f.read())
