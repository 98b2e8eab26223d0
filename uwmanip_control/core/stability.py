"""Discrete-time check of a gain set at a sample period dt.  Pure Python.

The laws are designed in continuous time; at a slow sample rate (about 60 Hz over a 9600 bps
link) a gain set that is fine at 1 kHz can chatter or diverge.  Per joint, treating the arm
as decoupled with an effective inertia M_i somewhere in ``inertia_bounds``:

1. Boundary layer (NRL laws).  Near s = 0 the reaching law is linear, s_dot = -kappa s, with
   kappa = k1 delta^(alpha-1) + k2 + k3 (the slope of fin inside the boundary layer plus
   tanh and the linear term).  One sample moves s by -kappa dt s; kappa dt > 1 overshoots the
   boundary layer every sample (chattering), kappa dt >= 2 diverges without TDE.
2. Eq. 17 (TDE laws).  With rho = Mbar / M the TDE error obeys a_{k+1} = rho v_k +
   (1 - rho) a_k, bounded only if |1 - rho| < 1, i.e. 0 < Mbar < 2 M for every inertia the
   joint can have.  Without inertia bounds this cannot be checked and the finding says so.
3. TDE loop (TDE laws).  The sampled loop of one joint, M qdd = tau with the law
   linearised at s = 0 (slope kappa), the TDE's acceleration difference, and the command
   reaching the actuator ``latency`` after the sample (a serial link adds 1.5 samples), is
   a linear map x_{k+1} = A x_k; its spectral radius must stay below 1 at both ends of the
   inertia range.  A radius whose decay rate -ln|z|/dt is below 1/s rings for seconds and
   is flagged.
4. Sign law: the discrete sliding band is |s| ~ epsilon dt, and the torque chatters by
   about 2 Mbar epsilon / rho; reported for information.

The inertia bounds are operator knowledge of the arm, not a model: the defaults are the
paper's arm in water (added mass included), +-10 % (see ``uwmanip_driver/mock/plant.py``).
"""

from dataclasses import dataclass
import enum
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import hardware, reaching_law
from uwmanip_control.core.sliding_mode import ControllerConfig

ARM_INERTIA_BOUNDS: Tuple[Tuple[float, float], ...] = hardware.INERTIA_BOUNDS_KGM2


class Severity(str, enum.Enum):
    OK = 'ok'
    INFO = 'info'
    WARN = 'warn'
    UNSTABLE = 'unstable'


@dataclass(frozen=True)
class Finding:
    joint: int
    rule: str
    severity: Severity
    value: float
    message: str

    def __str__(self) -> str:
        return f'[{self.severity.value}] joint {self.joint + 1} {self.rule}: {self.message}'


def linear_gain(cfg: ControllerConfig, i: int) -> float:
    """kappa_i [1/s]: slope of the reaching term at s = 0 (sign law: k3 only)."""
    if cfg.law.uses_nrl:
        return reaching_law.linear_gain_nrl(cfg.k1[i], cfg.k2[i], cfg.k3[i], cfg.alpha[i],
                                            cfg.delta[i], cfg.fin_form)
    return cfg.k3[i]


def loop_radius(inertia: float, mbar: float, c: float, kappa: float, dt: float,
                latency: float = 0.0, measured_torque: bool = True) -> float:
    """Spectral radius of the linearised sampled TDE loop of one joint (rule 3).

    inertia M [kg m^2], mbar [kg m^2], c [1/s], kappa [1/s], dt [s], latency [s] from the
    sample to the command taking effect.  With ``measured_torque`` TDE pairs each
    acceleration with the torque applied over its interval (a fraction of two commands when
    the latency is not a whole number of samples), else with the previous command.
    """
    m = int(math.floor(latency / dt + 1e-9))
    f = latency / dt - m
    size = m + 5  # q, qd, qd_prev, u_{k-1} ... u_{k-m-2}

    def step(x: List[float]) -> List[float]:
        q, qd, qd_prev = x[0], x[1], x[2]
        us = list(x[3:])
        applied_prev = (1.0 - f) * us[m] + f * us[m + 1]
        a = (qd - qd_prev) / dt
        h = (applied_prev if measured_torque else us[0]) - mbar * a
        e, ed = -q, -qd
        u = mbar * (c * ed + kappa * (c * e + ed)) + h
        us = [u] + us[:-1]
        acc = ((1.0 - f) * us[m] + f * us[m + 1]) / inertia
        return [q + dt * qd + 0.5 * dt * dt * acc, qd + dt * acc, qd] + us

    cols = [step([1.0 if i == j else 0.0 for i in range(size)]) for j in range(size)]
    a = np.array(cols).T
    return float(max(abs(np.linalg.eigvals(a))))


def check(cfg: ControllerConfig, dt: float,
          inertia_bounds: Optional[Sequence[Sequence[float]]] = None,
          latency: float = 0.0) -> List[Finding]:
    """Check every joint; the worst severity decides (see module docstring)."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt={dt!r} must be > 0 s')
    out: List[Finding] = []
    for i in range(cfg.n_joints):
        kappa = linear_gain(cfg, i)
        kdt = kappa * dt
        if cfg.law.uses_nrl:
            sev = Severity.OK if kdt < 1.0 else (
                Severity.WARN if kdt < 2.0 or cfg.law.uses_tde else Severity.UNSTABLE)
            out.append(Finding(i, 'boundary_layer', sev, kdt,
                               f'kappa*dt = {kdt:.3f} (kappa = k1*delta^(alpha-1)+k2+k3 = '
                               f'{kappa:.1f} 1/s); needs < 1 to resolve the linear segment'))
        else:
            band = cfg.epsilon[i] * dt
            out.append(Finding(i, 'sign_band', Severity.INFO, band,
                               f'sign law: quasi-sliding band |s| ~ epsilon*dt = {band:.4f} '
                               'rad/s, chattering by design'))
        if not cfg.law.uses_tde:
            continue
        if inertia_bounds is None or i >= len(inertia_bounds):
            out.append(Finding(i, 'eq17', Severity.INFO, math.nan,
                               'no inertia bounds given: Eq. 17 cannot be checked'))
            continue
        m_lo, m_hi = inertia_bounds[i]
        rhos = (cfg.mbar[i] / m_hi, cfg.mbar[i] / m_lo)
        worst = max(abs(1.0 - r) for r in rhos)
        out.append(Finding(i, 'eq17', Severity.OK if worst < 1.0 else Severity.UNSTABLE, worst,
                           f'|1 - Mbar/M| <= {worst:.3f} for M in [{m_lo}, {m_hi}] kg m^2 '
                           '(needs < 1)'))
        radius = max(loop_radius(m, cfg.mbar[i], cfg.c[i], kappa, dt, latency)
                     for m in (m_lo, m_hi))
        decay = -math.log(radius) / dt if radius > 0.0 else math.inf
        if radius >= 1.0:
            sev = Severity.UNSTABLE
        elif decay < 1.0:
            sev = Severity.WARN
        else:
            sev = Severity.OK
        out.append(Finding(i, 'tde_loop', sev, radius,
                           f'pole radius {radius:.4f} (decay {decay:.2f} 1/s) at dt = '
                           f'{dt * 1e3:.2f} ms, latency {latency * 1e3:.1f} ms; needs < 1, '
                           'decay >= 1/s'))
        if not cfg.law.uses_nrl:
            amp = 2.0 * cfg.mbar[i] * cfg.epsilon[i] / max(rhos[0], 1e-9)
            out.append(Finding(i, 'sign_chatter', Severity.INFO, amp,
                               f'sign-law torque chattering up to ~{amp:.2f} N m pk-pk'))
    return out


def worst(findings: Sequence[Finding]) -> Severity:
    order = [Severity.OK, Severity.INFO, Severity.WARN, Severity.UNSTABLE]
    return max((f.severity for f in findings), key=order.index, default=Severity.OK)
