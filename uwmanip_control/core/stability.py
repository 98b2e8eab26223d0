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
   a linear map x_{k+1} = A x_k (with the law's latency compensation and TDE extrapolation,
   ``lead_time`` and ``tde_lead_time``, in it); its spectral radius must stay below 1 at both
   ends of the inertia range.  A radius whose decay rate -ln|z|/dt is below 1/s rings for
   seconds: below 0.1 1/s a warning, between the two for information.
4. Sign law: the discrete sliding band is |s| ~ epsilon dt, and the torque chatters by
   about 2 Mbar epsilon / rho; reported for information.
5. Coupled (TDE laws, given inertia matrices).  Rules 2 and 3 again with the joints coupled
   by the full inertia matrix M(q2): the spectral radius of I - M^-1 Mbar, and the sampled
   loop of both joints together (``coupled_loop_radius``).  The shoulder feels
   M11 - M12^2 / M22 when the elbow is free, well below M11, so a shoulder Mbar that rule 3
   approves can make the coupled loop unstable.  Still linearised at rest: gravity's
   stiffness, drag and the saturation are not in it.

The reference is zero in the linearisation, so the reference preview
(``reference_lead_time``, feedforward) is in none of the rules: it cannot make a stable loop
unstable, and the check cannot rate what it does to the tracking.

The inertia bounds are operator knowledge of the arm, not a model: the defaults are the
paper's arm in water (added mass included), +-10 % (see ``uwmanip_driver/mock/plant.py``).
"""

from dataclasses import dataclass
import enum
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import arm_description, hardware, reaching_law
from uwmanip_control.core.sliding_mode import ControllerConfig

ARM_INERTIA_BOUNDS: Tuple[Tuple[float, float], ...] = hardware.INERTIA_BOUNDS_KGM2
# [1/s] a sampled loop's slowest mode: below WARN_DECAY_PER_S (10 s to decay by e) a WARN,
# below SLOW_DECAY_PER_S an INFO.  (The tuner keeps its own design margin above the first:
# ``tune_scoring.Constraints.min_decay``, 0.25 1/s at the nominal period.)
WARN_DECAY_PER_S = 0.1
SLOW_DECAY_PER_S = 1.0
DECAY_RULE = (f'needs < 1; a decay below {WARN_DECAY_PER_S:g} 1/s warns, below '
              f'{SLOW_DECAY_PER_S:g} 1/s is slow')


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
        where = 'joints coupled' if self.joint < 0 else f'joint {self.joint + 1}'
        return f'[{self.severity.value}] {where} {self.rule}: {self.message}'


def linear_gain(cfg: ControllerConfig, i: int) -> float:
    """kappa_i [1/s]: slope of the reaching term at s = 0 (sign law: k3 only)."""
    if cfg.law.uses_nrl:
        return reaching_law.linear_gain_nrl(cfg.k1[i], cfg.k2[i], cfg.k3[i], cfg.alpha[i],
                                            cfg.delta[i], cfg.fin_form)
    return cfg.k3[i]


def loop_radius(inertia: float, mbar: float, c: float, kappa: float, dt: float,
                latency: float = 0.0, measured_torque: bool = True, lead: float = 0.0,
                tde_lead: float = 0.0) -> float:
    """Spectral radius of the linearised sampled TDE loop of one joint (rule 3).

    inertia M [kg m^2], mbar [kg m^2], c [1/s], kappa [1/s], dt [s], latency [s] from the
    sample to the command taking effect.  With ``measured_torque`` TDE pairs each
    acceleration with the torque applied over its interval (a fraction of two commands when
    the latency is not a whole number of samples), else with the previous command.
    ``lead`` [s]: the law's latency compensation (``ControllerConfig.lead_time``);
    ``tde_lead`` [s]: its TDE extrapolation (``ControllerConfig.tde_lead_time``).
    """
    return coupled_loop_radius(((inertia,),), (mbar,), (c,), (kappa,), dt, latency,
                               measured_torque, lead, tde_lead)


def coupled_loop_radius(inertia: Sequence[Sequence[float]], mbar: Sequence[float],
                        c: Sequence[float], kappa: Sequence[float], dt: float,
                        latency: float = 0.0, measured_torque: bool = True,
                        lead: float = 0.0, tde_lead: float = 0.0) -> float:
    """Spectral radius of the sampled TDE loop of n joints coupled by their inertia matrix.

    The arm linearised at rest, M qdd = tau with the full n x n M [kg m^2] (its
    off-diagonal terms couple the joints), each joint's law linearised at s = 0 with its
    own slope kappa_i, TDE with the diagonal Mbar (extrapolated ``tde_lead`` [s] ahead from
    its last two samples), and the commands reaching the actuators ``latency`` [s] after the
    sample; otherwise as ``loop_radius``.
    """
    n = len(mbar)
    m = int(math.floor(latency / dt + 1e-9))
    f = latency / dt - m
    # Per joint: q, qd, qd_prev, [H_hat_prev,] u_{k-1} ... u_{k-m-2}.  H_hat_prev only with
    # the extrapolation on: off, it adds only a zero eigenvalue, and a quarter to the time.
    held = 4 if tde_lead else 3  # the states before the commands
    per = m + 2 + held
    inv = np.linalg.inv(np.asarray(inertia, dtype=float))

    def step(x: np.ndarray) -> np.ndarray:
        out = np.empty_like(x)
        applied = np.empty(n)
        for i in range(n):
            q, qd, qd_prev = x[i * per:i * per + 3]
            us = x[i * per + held:(i + 1) * per]
            applied_prev = (1.0 - f) * us[m] + f * us[m + 1]
            a = (qd - qd_prev) / dt
            h = (applied_prev if measured_torque else us[0]) - mbar[i] * a
            if tde_lead:  # the TDE extrapolation
                out[i * per + 3] = h
                h = h + tde_lead * (h - x[i * per + 3]) / dt
            # The law acts on the state predicted ``lead`` ahead with TDE's acceleration.
            e, ed = -(q + qd * lead + 0.5 * a * lead * lead), -(qd + a * lead)
            u = mbar[i] * (c[i] * ed + kappa[i] * (c[i] * e + ed)) + h
            shifted = np.concatenate(([u], us[:-1]))
            out[i * per + held:(i + 1) * per] = shifted
            applied[i] = (1.0 - f) * shifted[m] + f * shifted[m + 1]
        acc = inv @ applied
        for i in range(n):
            q, qd = x[i * per], x[i * per + 1]
            out[i * per] = q + dt * qd + 0.5 * dt * dt * acc[i]
            out[i * per + 1] = qd + dt * acc[i]
            out[i * per + 2] = qd
        return out

    size = n * per
    a = np.column_stack([step(np.eye(size)[j]) for j in range(size)])
    return float(max(abs(np.linalg.eigvals(a))))


def arm_inertia_matrices(samples: int = 13, scales: Sequence[float] = (0.9, 1.0, 1.1)
                         ) -> List[Tuple[Tuple[float, float], Tuple[float, float]]]:
    """Return the nominal arm's M(q2) [kg m^2] over joint 2's range, scaled by the model error.

    From ``config/uwmanip.urdf`` (core.arm_description.inertia_terms, in water): q2 at
    ``samples`` points between its position limits, each matrix times every scale (the
    Section 4.3 uncertainty is +-10 % on M).  Operator knowledge of the arm, as the inertia
    bounds are; the controller's law never uses it.
    """
    desc = arm_description.description()
    terms = arm_description.inertia_terms(desc.links)
    lo, hi = desc.joints[1].lower, desc.joints[1].upper
    out = []
    for k in range(samples):
        mat = terms.matrix(lo + (hi - lo) * k / max(1, samples - 1))
        out += [tuple(tuple(x * sc for x in row) for row in mat) for sc in scales]
    return out


def decay_rate(radius: float, dt: float) -> float:
    """Return the decay rate -ln(radius) / dt [1/s] of a sampled loop's slowest mode."""
    return -math.log(radius) / dt if radius > 0.0 else math.inf


def loop_severity(radius: float, dt: float) -> Tuple[Severity, float]:
    """Judge a sampled loop's pole radius at period dt [s]; (severity, decay rate [1/s]).

    UNSTABLE at a radius of 1 or more; WARN when the decay rate -ln(radius) / dt is below
    ``WARN_DECAY_PER_S`` (it rings for tens of seconds); INFO below ``SLOW_DECAY_PER_S`` (it
    rings for seconds in the linearisation at rest: stable, said for information); else OK.
    """
    decay = decay_rate(radius, dt)
    if radius >= 1.0:
        return Severity.UNSTABLE, decay
    if decay < WARN_DECAY_PER_S:
        return Severity.WARN, decay
    return (Severity.INFO if decay < SLOW_DECAY_PER_S else Severity.OK), decay


def check(cfg: ControllerConfig, dt: float,
          inertia_bounds: Optional[Sequence[Sequence[float]]] = None,
          latency: float = 0.0,
          inertia_matrices: Optional[Sequence[Sequence[Sequence[float]]]] = None
          ) -> List[Finding]:
    """Check every joint, then the joints coupled; the worst severity decides.

    ``inertia_matrices``: n x n inertia matrices [kg m^2] the arm can have (rule 5, e.g.
    ``arm_inertia_matrices()``); None skips the coupled rules.
    """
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
        radius = max(loop_radius(m, cfg.mbar[i], cfg.c[i], kappa, dt, latency,
                                 lead=cfg.lead_time, tde_lead=cfg.tde_lead_time)
                     for m in (m_lo, m_hi))
        sev, decay = loop_severity(radius, dt)
        out.append(Finding(i, 'tde_loop', sev, radius,
                           f'pole radius {radius:.4f} (decay {decay:.2f} 1/s) at dt = '
                           f'{dt * 1e3:.2f} ms, latency {latency * 1e3:.1f} ms; {DECAY_RULE}'))
        if not cfg.law.uses_nrl:
            amp = 2.0 * cfg.mbar[i] * cfg.epsilon[i] / max(rhos[0], 1e-9)
            out.append(Finding(i, 'sign_chatter', Severity.INFO, amp,
                               f'sign-law torque chattering up to ~{amp:.2f} N m pk-pk'))
    if inertia_matrices and cfg.law.uses_tde:
        out += coupled(cfg, dt, inertia_matrices, latency)
    return out


def coupled(cfg: ControllerConfig, dt: float,
            inertia_matrices: Sequence[Sequence[Sequence[float]]],
            latency: float = 0.0) -> List[Finding]:
    """Rule 5: Eq. 17 and the TDE loop with the joints coupled by M (TDE laws).

    Eq. 17 coupled: the TDE error obeys a_{k+1} = (I - M^-1 Mbar) a_k + ..., bounded only
    if the spectral radius of I - M^-1 Mbar is below 1 for every M.  The loop: the largest
    ``coupled_loop_radius`` over the matrices.  The off-diagonal inertia lowers the
    inertia a joint feels when the other moves freely (the shoulder's M11 - M12^2 / M22),
    which the per-joint rules 2 and 3 cannot see.
    """
    n = cfg.n_joints
    kappas = [linear_gain(cfg, i) for i in range(n)]
    mbar = np.diag(cfg.mbar)
    worst17, worst_loop, where = 0.0, 0.0, None
    for mat in inertia_matrices:
        arr = np.asarray(mat, dtype=float)
        if arr.shape != (n, n):
            raise ValueError(f'inertia matrix of shape {arr.shape}, expected ({n}, {n})')
        worst17 = max(worst17, float(max(abs(np.linalg.eigvals(
            np.eye(n) - np.linalg.solve(arr, mbar))))))
        radius = coupled_loop_radius(arr, cfg.mbar, cfg.c, kappas, dt, latency,
                                     lead=cfg.lead_time, tde_lead=cfg.tde_lead_time)
        if radius > worst_loop:
            worst_loop, where = radius, arr
    loop_sev, decay = loop_severity(worst_loop, dt)
    m11 = float(where[0][0]) if where is not None else math.nan
    return [
        Finding(-1, 'eq17_coupled', Severity.OK if worst17 < 1.0 else Severity.UNSTABLE,
                worst17, f'spectral radius of I - M^-1 Mbar <= {worst17:.3f} over '
                f'{len(inertia_matrices)} inertia matrices (needs < 1)'),
        Finding(-1, 'tde_loop_coupled', loop_sev, worst_loop,
                f'pole radius {worst_loop:.4f} (decay {decay:.2f} 1/s) with the joints '
                f'coupled, worst at M11 = {m11:.3f} kg m^2; dt = {dt * 1e3:.2f} ms, latency '
                f'{latency * 1e3:.1f} ms; {DECAY_RULE}'),
    ]


def worst(findings: Sequence[Finding]) -> Severity:
    order = [Severity.OK, Severity.INFO, Severity.WARN, Severity.UNSTABLE]
    return max((f.severity for f in findings), key=order.index, default=Severity.OK)
