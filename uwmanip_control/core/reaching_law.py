"""Reaching terms of the sliding-mode laws (paper Eq. 8-10).  Pure Python, per joint.

The sliding variable is s = c e + e_dot [rad/s] (Eq. 4) with e = q_r - q.  Every term below
is odd in s and has the sign of s, so it pushes s towards zero: the reaching law is
s_dot = -reaching(s).
"""

import math


def sign(s: float) -> float:
    """sgn(s) with sgn(0) = 0."""
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


def fin(s: float, alpha: float, delta: float) -> float:
    """Evaluate the power function of Eq. 10, made continuous at |s| = delta.

    |s|^alpha sgn(s) outside the boundary layer |s| > delta, and the straight line
    s delta^(alpha - 1) inside it.  The paper prints s / delta for the inner segment, which
    jumps from 1 to delta^alpha at the edge (from 1 to 0.1 at the Table 3 values); the line
    through the origin and (delta, delta^alpha) is the continuous form of the same law (the
    'fal' function of active disturbance rejection control).  Its slope, the linear gain of
    the law near s = 0, is delta^(alpha - 1) [per (rad/s)^(1 - alpha)].
    """
    a = s if s >= 0.0 else -s
    if a > delta:
        return math.copysign(a ** alpha, s)
    return s * delta ** (alpha - 1.0)


def fin_slope(alpha: float, delta: float) -> float:
    """Return d fin / ds inside the boundary layer."""
    return delta ** (alpha - 1.0)


def sign_reaching(s: float, epsilon: float, k: float) -> float:
    """Reaching term of Eq. 8: epsilon sgn(s) + k s [rad/s^2]."""
    return epsilon * sign(s) + k * s


def nrl_reaching(s: float, k1: float, k2: float, k3: float, alpha: float, delta: float) -> float:
    """Reaching term of Eq. 9 and 11: k1 fin(s) + k2 tanh(s) + k3 s [rad/s^2]."""
    return k1 * fin(s, alpha, delta) + k2 * math.tanh(s) + k3 * s


def linear_gain_nrl(k1: float, k2: float, k3: float, alpha: float, delta: float) -> float:
    """Slope of the NRL reaching term at s = 0 [1/s]: k1 delta^(alpha-1) + k2 + k3."""
    return k1 * fin_slope(alpha, delta) + k2 + k3
