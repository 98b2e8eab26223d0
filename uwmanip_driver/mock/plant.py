"""The paper's 2-link underwater arm (Eq. 1) with strip-theory hydrodynamics.  Pure Python.

Only the mock hardware uses this model; the controllers never see it.

Conventions
-----------
* The arm moves in a vertical plane.  q1 is the shoulder angle [rad] of link 1 from hanging
  straight down, positive counter-clockwise seen with x right and y up; q2 is the elbow
  angle [rad] of link 2 relative to link 1, 0 = in line with link 1.  At q = (pi/2, pi/2)
  link 1 is horizontal and link 2 points straight up.
* Torques tau [N m] act in the direction of increasing q.

Derivation of what the paper leaves out
---------------------------------------
* The defaults come from ``config/uwmanip.urdf`` (the arm described once):
  masses 10 / 7 kg and inertias 0.336 / 0.135 kg m^2 are Table 2; l1 = 0.3 m is Table 1.
  The Table 2 inertias match a uniform rod about its *joint* (m l^2 / 3: 0.30 for link 1),
  so they are read as inertias about the joint axis; link 2's length then follows from
  0.135 = 7 l2^2 / 3, l2 = 0.2405 m.  Centres of mass are at mid-length (the paper's
  uniform-link assumption).
* The link diameter D = 0.127 m (a 5-inch tube) is calibrated so that the wet holding torque
  at q = (pi/2, pi/2) is 20.8 N m, the midpoint of the 19.28-22.36 N m band of Section 4.2:
  the dry links need 35.3 N m there, buoyancy of the displaced volume carries the rest.
* Hydrodynamics by Morison strip theory along each link, per unit length:
  added mass rho C_A pi D^2/4 on the normal acceleration (C_A = 1, circular cylinder),
  fluid inertia rho C_M pi D^2/4 du/dt of the wave (C_M = 1 + C_A = 2), and quadratic drag
  1/2 rho C_D D u_rel |u_rel| on the normal velocity relative to the water (C_D = 1.1, the
  low-Keulegan-Carpenter range 1.0-1.2).  The paper's Eq. 18 squares the acceleration term,
  which is not dimensionally a force; the linear Morison form is used instead.
* Added mass enters the inertia matrix through the kinetic energy of the normal motion, so
  the total M(q) keeps the Lagrangian structure: C follows from M by Christoffel symbols
  and M_dot - 2C is skew-symmetric.
* Model uncertainty (Section 4.3) scales the true plant against the nominal one:
  M_true = (1 + dM) M, C_true = (1 + dC) C, D_true = (1 + dD) D, G_true = (1 + dG) G.
"""

from dataclasses import dataclass, field
import math
from typing import NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core import hardware
from uwmanip_control.core.arm_description import description, inertia_terms, LinkDescription
from uwmanip_control.core.validation import ParameterError
from uwmanip_driver.mock.waves import GRAVITY, SwayField, WaveField

ARM = description()  # config/uwmanip.urdf: masses, inertias, lengths, diameters

State = Tuple[float, float, float, float]  # (q1, q2, qd1, qd2) [rad, rad, rad/s, rad/s]


# Three-point Gauss-Legendre nodes and weights on [0, 1].
_GL_X = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
_GL_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


@dataclass(frozen=True)
class Uncertainty:
    """Relative model errors of the true plant against the nominal (Section 4.3)."""

    d_m: float = 0.0
    d_c: float = 0.0
    d_d: float = 0.0
    d_g: float = 0.0

    @staticmethod
    def paper() -> 'Uncertainty':
        """Return the Section 4.3 errors: dM = 0.1 M, dC = 0.1 C, dD = -0.1 D, dG = 0.2 G."""
        return Uncertainty(0.1, 0.1, -0.1, 0.2)


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters; defaults are the paper's arm (see module docstring)."""

    masses: Tuple[float, float] = tuple(link.mass for link in ARM.links)  # [kg]
    joint_inertias: Tuple[float, float] = tuple(  # about each joint [kg m^2]
        round(link.joint_inertia, 9) for link in ARM.links)
    lengths: Tuple[float, float] = tuple(link.length for link in ARM.links)  # [m]
    diameters: Tuple[float, float] = tuple(link.diameter for link in ARM.links)  # [m]
    rotor_inertias: Tuple[float, float] = (0.0, 0.0)  # actuator inertia at output [kg m^2]
    rho: float = 1000.0  # water density [kg/m^3]
    c_d: float = 1.1  # drag coefficient [-]
    c_a: float = 1.0  # added-mass coefficient [-]; C_M = 1 + C_A
    gravity: float = GRAVITY  # [m/s^2]
    torque_limits: Tuple[float, float] = hardware.PEAK_TORQUE_NM  # [N m]
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    submerged: bool = True  # False: in air (no buoyancy, drag or added mass)

    def validate(self) -> None:
        """Raise ParameterError naming the first parameter out of range."""
        for name in ('masses', 'joint_inertias', 'lengths', 'torque_limits'):
            for v in getattr(self, name):
                if not (math.isfinite(v) and v > 0.0):
                    raise ParameterError(f'arm parameter {name}', getattr(self, name), '> 0')
        for name in ('diameters', 'rotor_inertias'):
            for v in getattr(self, name):
                if not (math.isfinite(v) and v >= 0.0):
                    raise ParameterError(f'arm parameter {name}', getattr(self, name), '>= 0')
        for i in range(2):
            lc = 0.5 * self.lengths[i]
            if self.joint_inertias[i] < self.masses[i] * lc * lc:
                raise ParameterError(
                    f'arm parameter joint_inertias[{i}]', self.joint_inertias[i],
                    f'at least m*(l/2)^2 = {self.masses[i] * lc * lc:.4f} (a positive '
                    'centroidal inertia)')
        for name in ('rho', 'c_d', 'c_a', 'gravity'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(f'arm parameter {name}', v, '>= 0')
        for name in ('d_m', 'd_c', 'd_d', 'd_g'):
            v = getattr(self.uncertainty, name)
            if not (math.isfinite(v) and -0.9 <= v <= 1.0):
                raise ParameterError(f'uncertainty {name}', v, 'in [-0.9, 1]')


class UnderwaterArm:
    """Equation 1: M(q) qdd + C(q, qd) qd + D(q, qd) qd + G(q) + tau_ex = tau.

    ``derivative`` and ``step`` are pure: time t [s] is an argument, nothing reads a clock.
    """

    def __init__(self, params: ArmParameters = ArmParameters(),
                 waves: Optional[WaveField] = None, sway: Optional[SwayField] = None) -> None:
        params.validate()
        self.params = params
        self.waves = waves
        self.sway = sway
        m1, m2 = params.masses
        l1, l2 = params.lengths
        lc1, lc2 = 0.5 * l1, 0.5 * l2
        wet = 1.0 if params.submerged else 0.0
        area = tuple(math.pi * d * d / 4.0 for d in params.diameters)
        unc = params.uncertainty
        km = 1.0 + unc.d_m
        # M11 = a1 + a2 cos q2 + a3 cos^2 q2, M12 = b1 + b2 cos q2, M22 = g22: the nominal
        # terms of the arm (core.arm_description), scaled by the model error.
        links = tuple(LinkDescription(f'link{i + 1}', params.masses[i], params.joint_inertias[i],
                                      params.lengths[i], params.diameters[i]) for i in range(2))
        nominal = inertia_terms(links, params.rho, params.c_a, params.rotor_inertias,
                                params.submerged)
        self._a1, self._a2, self._a3 = km * nominal.a1, km * nominal.a2, km * nominal.a3
        self._b1, self._b2, self._g22 = km * nominal.b1, km * nominal.b2, km * nominal.g22
        self._kc = (1.0 + unc.d_c) / km  # C from the true M, rescaled to (1 + dC) C_nominal
        kg = (1.0 + unc.d_g) * params.gravity
        self._w1 = kg * (m1 - wet * params.rho * area[0] * l1)  # wet weight [N] / g * g
        self._w2 = kg * (m2 - wet * params.rho * area[1] * l2)
        self._kd1 = wet * (1.0 + unc.d_d) * 0.5 * params.rho * params.c_d * params.diameters[0]
        self._kd2 = wet * (1.0 + unc.d_d) * 0.5 * params.rho * params.c_d * params.diameters[1]
        self._ki1 = wet * params.rho * (1.0 + params.c_a) * area[0]
        self._ki2 = wet * params.rho * (1.0 + params.c_a) * area[1]
        self._l1, self._l2, self._lc1, self._lc2 = l1, l2, lc1, lc2
        self._lim = params.torque_limits
        # The constants of the inlined derivative, pre-multiplied.  Wet masses [kg]: a base
        # accelerating at a_b puts -m_wet a_b on each link's centre.
        x1 = tuple(x * l1 for x in _GL_X)
        x2 = tuple(x * l2 for x in _GL_X)
        self.constants = PlantConstants(
            a1=self._a1, a2=self._a2, a3=self._a3, b1=self._b1, b2=self._b2, g22=self._g22,
            kc=self._kc, g1c=self._w1 * lc1 + self._w2 * l1, w2lc2=self._w2 * lc2,
            wet=1.0 if (self._kd1 or self._ki1) else 0.0, x0=x1[0], x1=x1[1], x2=x1[2],
            y0=x2[0], y1=x2[1], y2=x2[2], kq1=_GL_W[0] * l1 * self._kd1,
            kq1m=_GL_W[1] * l1 * self._kd1, kq2=_GL_W[0] * l2 * self._kd2,
            kq2m=_GL_W[1] * l2 * self._kd2, fi1=self._ki1 * l1 * l1 * 0.5, ki2=self._ki2,
            l1=l1, l2=l2, hl2=0.5 * l2 * l2, lim1=float(self._lim[0]),
            lim2=float(self._lim[1]), mw1=m1 - wet * params.rho * area[0] * l1,
            mw2=m2 - wet * params.rho * area[1] * l2, lc1=lc1, lc2=lc2)

    # ----------------------------------------------------------------- model terms
    def mass_matrix(self, q: Sequence[float]) -> Tuple[Tuple[float, float], Tuple[float, float]]:
        """Total inertia M(q) [kg m^2], rigid body plus added mass."""
        c2 = math.cos(q[1])
        m12 = self._b1 + self._b2 * c2
        return ((self._a1 + self._a2 * c2 + self._a3 * c2 * c2, m12), (m12, self._g22))

    def coriolis_matrix(self, q: Sequence[float], qd: Sequence[float]):
        """C(q, qd) [kg m^2/s] from the Christoffel symbols of M (scaled by the uncertainty)."""
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        dm11 = -s2 * (self._a2 + 2.0 * self._a3 * c2) * self._kc
        dm12 = -self._b2 * s2 * self._kc
        return ((0.5 * dm11 * qd[1], 0.5 * dm11 * qd[0] + dm12 * qd[1]),
                (-0.5 * dm11 * qd[0], 0.0))

    def gravity_vector(self, q: Sequence[float]) -> Tuple[float, float]:
        """G(q) [N m]: weight less buoyancy, 0 when hanging down."""
        s1 = math.sin(q[0])
        s12 = math.sin(q[0] + q[1])
        g2 = self._w2 * self._lc2 * s12
        return (self._w1 * self._lc1 * s1 + self._w2 * self._l1 * s1 + g2, g2)

    def potential_energy(self, q: Sequence[float]) -> float:
        """Potential of weight and buoyancy [J], 0 when hanging down."""
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        return (self._w1 * self._lc1 * (1.0 - c1)
                + self._w2 * (self._l1 * (1.0 - c1) + self._lc2 * (1.0 - c12)))

    def energy(self, state: State) -> float:
        """Kinetic (with added mass) plus potential energy [J]."""
        q, qd = state[:2], state[2:]
        m = self.mass_matrix(q)
        ke = 0.5 * (m[0][0] * qd[0] ** 2 + 2.0 * m[0][1] * qd[0] * qd[1] + m[1][1] * qd[1] ** 2)
        return ke + self.potential_energy(q)

    def saturate(self, tau: Sequence[float]) -> Tuple[float, float]:
        """Clamp torques [N m] to the actuators' limits."""
        l1, l2 = self._lim
        return (min(max(tau[0], -l1), l1), min(max(tau[1], -l2), l2))

    def hydro_forces(self, state: State, wave: Tuple[float, float, float, float]):
        """Generalised drag and wave-inertia torques [N m] on the joints."""
        q1, q2, qd1, qd2 = state
        ux, uy, ax, ay = wave
        c1, s1 = math.cos(q1), math.sin(q1)
        c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
        c2 = math.cos(q2)
        l1, l2 = self._l1, self._l2
        # Link 1: normal relative velocity r(x) = x qd1 - u.n1.
        un1 = ux * c1 + uy * s1
        kd1 = self._kd1
        t1 = self._ki1 * (ax * c1 + ay * s1) * l1 * l1 * 0.5
        for xi, wi in zip(_GL_X, _GL_W):
            x = xi * l1
            r = x * qd1 - un1
            t1 -= wi * l1 * kd1 * r * abs(r) * x
        # Link 2: r(x) = l1 cos q2 qd1 + x (qd1 + qd2) - u.n2, lever (l1 cos q2 + x) on joint 1.
        un2 = ux * c12 + uy * s12
        fi2 = self._ki2 * (ax * c12 + ay * s12)
        a = l1 * c2
        w = qd1 + qd2
        t2 = fi2 * l2 * l2 * 0.5
        t1 += fi2 * (a * l2 + l2 * l2 * 0.5)
        kd2 = self._kd2
        for xi, wi in zip(_GL_X, _GL_W):
            x = xi * l2
            r = a * qd1 + x * w - un2
            f = wi * l2 * kd2 * r * abs(r)
            t1 -= f * (a + x)
            t2 -= f * x
        return t1, t2

    # ----------------------------------------------------------------- integration
    def derivative(self, state: State, tau: Sequence[float],
                   wave: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                   base_accel: float = 0.0) -> State:
        """d(state)/dt for applied joint torques tau [N m] and water kinematics ``wave``.

        ``wave`` is the flow relative to the arm's base; ``base_accel`` [m/s^2] the base's
        horizontal acceleration, whose pseudo-force acts on each link's wet mass.

        The hot path of every simulation: ``joint_acceleration``, with hydro_forces inlined
        and its 3-point Gauss-Legendre sums unrolled (tests check both give the same torques).
        """
        q1, q2, qd1, qd2 = state
        ux, uy, ax, ay = wave
        a1, a2 = joint_acceleration(self.constants, q1, q2, qd1, qd2, tau[0], tau[1],
                                    ux, uy, ax, ay, base_accel)
        return (qd1, qd2, a1, a2)

    def step(self, t: float, state: State, tau: Sequence[float], dt: float) -> State:
        """Advance one fixed RK4 step of dt [s] from time t [s], torque held (ZOH, saturated)."""
        return self.step_applied(t, state, self.saturate(tau), dt)

    def step_applied(self, t: float, state: State, tau: Sequence[float], dt: float) -> State:
        """``step`` for a torque that is already within the actuators' limits."""
        w0, e0 = self.flow(t)
        wm, em = self.flow(t + 0.5 * dt)
        w1, e1 = self.flow(t + dt)
        q1, q2, v1, v2 = state
        return rk4_step(self.constants, q1, q2, v1, v2, tau[0], tau[1], (*w0, e0), (*wm, em),
                        (*w1, e1), dt)

    def flow(self, t: float) -> Tuple[Tuple[float, float, float, float], float]:
        """((ux, uy, ax, ay) of the water relative to the base, base acceleration) at t [s].

        The waves' velocity and acceleration less the base's sway (horizontal, in the arm's
        plane); still water and a fixed base give zeros.
        """
        wave = self.waves.kinematics(t) if self.waves is not None else (0.0, 0.0, 0.0, 0.0)
        if self.sway is None:
            return wave, 0.0
        vb, ab = self.sway.kinematics(t)
        return (wave[0] - vb, wave[1], wave[2] - ab, wave[3]), ab

    def holding_torque(self, q: Sequence[float]) -> Tuple[float, float]:
        """Return the static torque [N m] that holds the arm still at q in still water."""
        return self.gravity_vector(q)


class PlantConstants(NamedTuple):
    """The plant's constants by name, as ``joint_acceleration`` reads them.

    M11 = a1 + (a2 + a3 c2) c2, M12 = b1 + b2 c2, M22 = g22 [kg m^2]; kc scales C; G is
    g1c s1 + w2lc2 s12 and w2lc2 s12 [N m]; wet (1.0 or 0.0) switches the hydrodynamics:
    x0..x2 and y0..y2 [m] the Gauss-Legendre stations along links 1 and 2, kq1, kq1m, kq2,
    kq2m their drag factors, fi1, ki2 the fluid-inertia factors, l1, l2, lc1, lc2 [m] the
    lengths and centres, hl2 = l2^2 / 2; lim1, lim2 [N m] the actuators' limits; mw1, mw2
    [kg] the wet masses the base's sway acts on.  ``UnderwaterArm.constants`` builds it; the
    study's engines read the same fields from a record array of them.
    """

    a1: float
    a2: float
    a3: float
    b1: float
    b2: float
    g22: float
    kc: float
    g1c: float
    w2lc2: float
    wet: float
    x0: float
    x1: float
    x2: float
    y0: float
    y1: float
    y2: float
    kq1: float
    kq1m: float
    kq2: float
    kq2m: float
    fi1: float
    ki2: float
    l1: float
    l2: float
    hl2: float
    lim1: float
    lim2: float
    mw1: float
    mw2: float
    lc1: float
    lc2: float


def joint_acceleration(k: PlantConstants, q1: float, q2: float, qd1: float, qd2: float,
                       t1: float, t2: float, ux: float, uy: float, ax: float, ay: float,
                       ab: float) -> Tuple[float, float]:
    """Return qdd [rad/s^2] of Eq. 1 for applied torques (t1, t2) [N m].

    (ux, uy) [m/s] and (ax, ay) [m/s^2]: the water's velocity and acceleration relative to
    the base; ab [m/s^2]: the base's horizontal acceleration.  Plain Python on floats, so
    the mock runs it as it is and the study compiles the same source with numba.
    """
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    c1 = math.cos(q1)
    s1 = math.sin(q1)
    c12 = c1 * c2 - s1 * s2
    s12 = s1 * c2 + c1 * s2
    m11 = k.a1 + (k.a2 + k.a3 * c2) * c2
    m12 = k.b1 + k.b2 * c2
    m22 = k.g22
    dm11 = -s2 * (k.a2 + 2.0 * k.a3 * c2) * k.kc
    dm12 = -k.b2 * s2 * k.kc
    g2 = k.w2lc2 * s12
    b1 = t1 - (dm11 * qd1 + dm12 * qd2) * qd2 - k.g1c * s1 - g2
    b2 = t2 + 0.5 * dm11 * qd1 * qd1 - g2
    if k.wet != 0.0:
        x0, x1, x2 = k.x0, k.x1, k.x2
        un1 = ux * c1 + uy * s1
        r0 = x0 * qd1 - un1
        r1 = x1 * qd1 - un1
        r2 = x2 * qd1 - un1
        b1 += (k.fi1 * (ax * c1 + ay * s1)
               - k.kq1 * (r0 * abs(r0) * x0 + r2 * abs(r2) * x2)
               - k.kq1m * r1 * abs(r1) * x1)
        un2 = ux * c12 + uy * s12
        fi2 = k.ki2 * (ax * c12 + ay * s12)
        a = k.l1 * c2
        w = qd1 + qd2
        y0, y1, y2 = k.y0, k.y1, k.y2
        aq = a * qd1 - un2
        r0 = aq + y0 * w
        r1 = aq + y1 * w
        r2 = aq + y2 * w
        f0 = k.kq2 * r0 * abs(r0)
        f1 = k.kq2m * r1 * abs(r1)
        f2 = k.kq2 * r2 * abs(r2)
        fsum = f0 + f1 + f2
        fx = f0 * y0 + f1 * y1 + f2 * y2
        hl = k.hl2
        b1 += fi2 * (a * k.l2 + hl) - fsum * a - fx
        b2 += fi2 * hl - fx
    if ab != 0.0:  # the moving base: -m_wet a_b at each link's centre
        fa2 = ab * k.mw2
        lever = k.l1 * c1 + k.lc2 * c12
        b1 -= ab * k.mw1 * k.lc1 * c1 + fa2 * lever
        b2 -= fa2 * k.lc2 * c12
    det = m11 * m22 - m12 * m12
    return (m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det


def rk4_step(k: PlantConstants, q1: float, q2: float, v1: float, v2: float, u1: float,
             u2: float, f0: Tuple[float, float, float, float, float],
             fm: Tuple[float, float, float, float, float],
             f1: Tuple[float, float, float, float, float],
             dt: float) -> Tuple[float, float, float, float]:
    """Advance (q1, q2, v1, v2) one RK4 step of dt [s] under the torques (u1, u2) [N m].

    f0, fm, f1: the flow (ux, uy, ax, ay, ab) at the step's start, middle and end
    (``UnderwaterArm.flow``).  Torques held over the step (zero-order hold).
    """
    h = 0.5 * dt
    a1, b1 = joint_acceleration(k, q1, q2, v1, v2, u1, u2, f0[0], f0[1], f0[2], f0[3], f0[4])
    k2v1 = v1 + h * a1
    k2v2 = v2 + h * b1
    a2, b2 = joint_acceleration(k, q1 + h * v1, q2 + h * v2, k2v1, k2v2, u1, u2,
                                fm[0], fm[1], fm[2], fm[3], fm[4])
    k3v1 = v1 + h * a2
    k3v2 = v2 + h * b2
    a3, b3 = joint_acceleration(k, q1 + h * k2v1, q2 + h * k2v2, k3v1, k3v2, u1, u2,
                                fm[0], fm[1], fm[2], fm[3], fm[4])
    k4v1 = v1 + dt * a3
    k4v2 = v2 + dt * b3
    a4, b4 = joint_acceleration(k, q1 + dt * k3v1, q2 + dt * k3v2, k4v1, k4v2, u1, u2,
                                f1[0], f1[1], f1[2], f1[3], f1[4])
    d6 = dt / 6.0
    return (q1 + d6 * (v1 + 2.0 * k2v1 + 2.0 * k3v1 + k4v1),
            q2 + d6 * (v2 + 2.0 * k2v2 + 2.0 * k3v2 + k4v2),
            v1 + d6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            v2 + d6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4))


def quantise(angle: float, counts_per_rev: int) -> float:
    """Round an angle [rad] to the encoder's resolution (counts per output revolution)."""
    step = 2.0 * math.pi / counts_per_rev
    return round(angle / step) * step
