"""Reaching terms of the sliding-mode laws (paper Eq. 8-10).  Pure Python, per joint.

The sliding variable is s = c e + e_dot [rad/s] (Eq. 4) with e = q_r - q.  Every term below
is odd in s and has the sign of s, so it pushes s towards zero: the reaching law is
s_dot = -reaching(s).
"""

import enum
import math


class FinForm(str, enum.Enum):
    """The inner segment of fin (Eq. 10), |s| <= delta.

    PAPER: s / delta, as Eq. 10 and 15 print it.  It jumps from 1 to delta^alpha at the
    layer's edge, and its slope near s = 0 is 1 / delta (100 at the Table 3 delta = 0.01).
    CONTINUOUS: s delta^(alpha - 1), the line through the origin and (delta, delta^alpha):
    continuous at the edge, slope delta^(alpha - 1) (10 at the Table 3 values).
    """

    PAPER = 'paper'
    CONTINUOUS = 'continuous'


def sign(s: float) -> float:
    """sgn(s) with sgn(0) = 0."""
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


def fin_value(s: float, alpha: float, delta: float, paper: bool) -> float:
    """``fin`` with its form as a flag (paper: s / delta inside the layer), for compiled loops."""
    a = abs(s)
    if a > delta:
        return math.copysign(a ** alpha, s)
    if paper:
        return s / delta
    return s * delta ** (alpha - 1.0)


def fin(s: float, alpha: float, delta: float, form: FinForm = FinForm.CONTINUOUS) -> float:
    """Evaluate the power function of Eq. 10 in either form of its inner segment.

    |s|^alpha sgn(s) outside the boundary layer |s| > delta.  Inside it, ``form`` PAPER
    gives s / delta as the paper prints it, which jumps from 1 to delta^alpha at the edge
    (from 1 to 0.1 at the Table 3 values); CONTINUOUS gives the straight line
    s delta^(alpha - 1) through the origin and (delta, delta^alpha), the continuous form
    (the 'fal' function of active disturbance rejection control).  The inner slope is the
    linear gain of the law near s = 0: ``fin_slope``.
    """
    return fin_value(s, alpha, delta, form is FinForm.PAPER)


def fin_slope(alpha: float, delta: float, form: FinForm = FinForm.CONTINUOUS) -> float:
    """Return d fin / ds inside the boundary layer [per (rad/s)^(1 - alpha)]."""
    if form is FinForm.PAPER:
        return 1.0 / delta
    return delta ** (alpha - 1.0)


def sign_reaching(s: float, epsilon: float, k: float) -> float:
    """Reaching term of Eq. 8: epsilon sgn(s) + k s [rad/s^2]."""
    return epsilon * sign(s) + k * s


def nrl_term(s: float, k1: float, k2: float, k3: float, alpha: float, delta: float,
             paper: bool) -> float:
    """``nrl_reaching`` with fin's form as a flag, for compiled loops."""
    return k1 * fin_value(s, alpha, delta, paper) + k2 * math.tanh(s) + k3 * s


def nrl_reaching(s: float, k1: float, k2: float, k3: float, alpha: float, delta: float,
                 form: FinForm = FinForm.CONTINUOUS) -> float:
    """Reaching term of Eq. 9 and 11: k1 fin(s) + k2 tanh(s) + k3 s [rad/s^2]."""
    return nrl_term(s, k1, k2, k3, alpha, delta, form is FinForm.PAPER)


def linear_gain_nrl(k1: float, k2: float, k3: float, alpha: float, delta: float,
                    form: FinForm = FinForm.CONTINUOUS) -> float:
    """Slope of the NRL reaching term at s = 0 [1/s]: k1 fin_slope + k2 + k3."""
    return k1 * fin_slope(alpha, delta, form) + k2 + k3
