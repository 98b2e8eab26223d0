"""The study's fast engines: ``loop.simulate`` in plain floats, one run or many.  No rclpy.

``run`` computes what ``loop.simulate`` computes, with the same floating-point operations in
the same order: the plant's RK4 (``UnderwaterArm.derivative`` written out, its constants
from ``UnderwaterArm.coefficients``), the wave table built once up front, the reference
sampled once up front, and the law of ``core.sliding_mode`` for two joints written out (TDE
delay buffer, acceleration low-pass, saturation).  ``loop.simulate`` stays the reference
that runs the real controller classes; ``test_engine.py`` holds them equal.

``_loop`` is plain Python that numba can compile.  With numba installed (the README's
install; ``python3-numba`` on a vehicle) it is compiled on first use and cached, which is
what makes a run 150x real time and more; without numba, or with ``UWMANIP_NO_JIT=1``, the
same source runs as plain Python (about 40x).  ``batch.py`` runs it over many runs at once,
in parallel across the cores.

The controller half of the loop still sees only measured q, qd, the sample time and its own
(or the measured) applied torques: the plant's constants are used by the plant half only.
"""

import math
import os
from typing import List, Optional, Sequence

import numpy as np

from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.core.trajectory import HoldProfile, SineProfile
from uwmanip_control.study.loop import prepare, preview_steps, RunResult, timing_steps
from uwmanip_control.study.scenarios import Scenario, setpoint_scenario, tracking_scenario
from uwmanip_driver.mock.plant import ArmParameters, UnderwaterArm
from uwmanip_driver.mock.waves import SwayField, WaveField

try:  # numba is optional: the same source runs as plain Python without it
    if os.environ.get('UWMANIP_NO_JIT', '') not in ('', '0'):
        raise ImportError('UWMANIP_NO_JIT is set')
    import numba
except ImportError:
    numba = None
prange = numba.prange if numba is not None else range

JIT = numba is not None  # True: the loops below are compiled
# The plant's constants in the order ``_loop`` reads them (UnderwaterArm.coefficients).
PLANT_KEYS = ('a1', 'a2', 'a3', 'b1', 'b2', 'g22', 'kc', 'g1c', 'w2lc2', 'wet', 'x1', 'x2',
              'kq1', 'kq1m', 'kq2', 'kq2m', 'fi1', 'ki2', 'l1', 'l2', 'hl2', 'torque_limits',
              'mw1', 'mw2', 'lc1', 'lc2')
N_STATS = 15  # the per-run figures ``_loop`` accumulates, see ``Stats``


def compiled(parallel: bool = False):
    """Compile a function with numba (cached, releasing the GIL), or leave it as it is."""
    def wrap(fn):
        if numba is None:
            return fn
        return numba.njit(cache=True, nogil=True, parallel=parallel)(fn)
    return wrap


def plant_vector(arm: UnderwaterArm) -> List[float]:
    """Return the plant's constants as a flat list of floats (``PLANT_KEYS``, tuples expanded)."""
    coefficients = arm.coefficients()
    out: List[float] = []
    for key in PLANT_KEYS:
        value = coefficients[key]
        out.extend(float(v) for v in (value if isinstance(value, tuple) else (value,)))
    return out


def law_vector(cfg: ControllerConfig) -> List[float]:
    """Return a two-joint law as one flat list of floats, in the order ``_loop`` reads it."""
    if cfg.n_joints != 2:
        raise ValueError('the fast engines run two joints')
    out = [1.0 if cfg.law.uses_tde else 0.0, 1.0 if cfg.law.uses_nrl else 0.0]
    for name in ('c', 'k1', 'k2', 'k3', 'alpha', 'delta', 'epsilon', 'mbar', 'torque_limits'):
        out.extend(float(v) for v in getattr(cfg, name))
    out += [cfg.accel_cutoff_hz, cfg.max_gap, float(cfg.delay_samples),
            1.0 if cfg.fin_form is FinForm.PAPER else 0.0, cfg.lead_time, cfg.tde_lead_time]
    out.extend(float(v) for v in cfg.reference_lead_time)
    return out


def wave_table(waves: Optional[WaveField], n: int, sway: Optional[SwayField] = None):
    """Flow rows (ux, uy, ax, ay relative to the base; a_b) at the half steps of n steps.

    The wave field's own look-up table (``WaveField.grid_array``) less the base's sway
    (``UnderwaterArm.flow``): the same floats the reference loop reads.  Still water and a
    fixed base give zeros.
    """
    table = np.zeros((5, 2 * n + 1))
    if waves is not None:
        table[:4] = waves.grid_array(2 * n + 1)
    if sway is not None:
        kin = np.array([sway.kinematics(i * sway.grid_step) for i in range(2 * n + 1)])
        table[0] -= kin[:, 0]
        table[2] -= kin[:, 1]
        table[4] = kin[:, 1]
    return table if JIT else table.tolist()


@compiled()
def _sine_table(amp, w, ph, off, n, dt, ahead, out):
    """SineProfile.sample at t = k dt (+ ahead), the same operations (math.sin, math.cos)."""
    for k in range(n):
        t = k * dt
        if ahead != 0.0:
            t = k * dt + ahead
        for i in range(2):
            x = w[i] * t + ph[i]
            sx = math.sin(x)
            cx = math.cos(x)
            out[k, i] = off[i] + amp[i] * sx
            out[k, 2 + i] = amp[i] * w[i] * cx
            out[k, 4 + i] = -amp[i] * w[i] * w[i] * sx


def reference_table(reference, n: int, dt: float, ahead: float = 0.0):
    """Sample ``reference`` at t = k dt + ahead, k < n: [p1, p2, v1, v2, a1, a2] per step."""
    if JIT and isinstance(reference, SineProfile) and len(reference.amplitude) == 2:
        out = np.empty((n, 6))
        _sine_table(*(np.asarray(x, dtype=np.float64) for x in (
            reference.amplitude, reference.frequency, reference.phase, reference.offset)),
            n, dt, ahead, out)
        return out
    if isinstance(reference, HoldProfile):
        row = [float(reference.position[0]), float(reference.position[1]), 0.0, 0.0, 0.0, 0.0]
        return np.tile(row, (n, 1)) if JIT else [row] * n
    out = []
    for k in range(n):
        p, v, a = reference.sample(k * dt + ahead if ahead else k * dt)
        out.append([p[0], p[1], v[0], v[1], a[0], a[1]])
    return np.asarray(out, dtype=np.float64).reshape(-1, 6) if JIT else out


def law_reference_table(reference, n: int, dt: float, lead: float, preview: int, ref):
    """Return the reference table the law reads, ``lead`` [s] ahead and ``preview`` rows longer.

    The extra rows let a joint's preview read rows ahead of the step; ``ref``, the run's
    own table, when both are 0.
    """
    if lead == 0.0 and preview == 0:
        return ref
    return reference_table(reference, n + preview, dt, lead)


def as_inputs(*values):
    """Return the inputs as ``_loop`` wants them: float arrays when compiled, lists when not."""
    if JIT:
        return tuple(np.asarray(v, dtype=np.float64) for v in values)
    return values


# Where ``_loop`` keeps each figure of a run (module constants: numba reads them as such).
ST_SUM_E2 = 0
ST_SUM_ABS_E_SS = 2
ST_TAU_MIN = 4
ST_TAU_MAX = 6
ST_OVERSHOOT = 8
ST_SAT = 10
ST_N_RMSE = 12
ST_N_SS = 13
ST_DIVERGED = 14


class Stats:
    """Indices of the figures ``_loop`` accumulates per run, joint j = 0, 1.

    SUM_E2 + j: sum of e^2 from ``from_k`` on; SUM_ABS_E_SS + j: sum of |e| over the steady
    state (from ``steady_k``); TAU_MIN/TAU_MAX + j: applied torque extremes over the steady
    state [N m]; OVERSHOOT + j: the largest excursion of e past zero after its first
    crossing (metrics.overshoot); N_RMSE, N_SS: sample counts; DIVERGED: step of divergence,
    -1 if none.
    """

    SUM_E2 = ST_SUM_E2
    SUM_ABS_E_SS = ST_SUM_ABS_E_SS
    TAU_MIN = ST_TAU_MIN
    TAU_MAX = ST_TAU_MAX
    OVERSHOOT = ST_OVERSHOOT
    SAT = ST_SAT
    N_RMSE = ST_N_RMSE
    N_SS = ST_N_SS
    DIVERGED = ST_DIVERGED


@compiled()
def _loop(pc, lc, ref, refc, wave, q01, q02, n, dt, every, lag, counts, measured_torque,
          rows, record, from_k, steady_k, stats):
    """Advance one run n plant steps; write rows if ``record``; accumulate ``stats``.

    pc: plant_vector, lc: law_vector, ref: reference_table, refc: the reference the law
    gets (``law_reference_table``: ``ref`` itself, or taken lead_time ahead, and with a
    preview rows enough longer), wave:
    wave_table; rows[k] gets (t, p1, p2, q1, q2, tau1, tau2, s1, s2) as ``loop.simulate``
    records them.
    """
    a1c, a2c, a3c, b1c, b2c = pc[0], pc[1], pc[2], pc[3], pc[4]
    g22, kc, g1c, w2lc2 = pc[5], pc[6], pc[7], pc[8]
    wet = pc[9] != 0.0
    x0, x1, x2, y0, y1, y2 = pc[10], pc[11], pc[12], pc[13], pc[14], pc[15]
    kq1, kq1m, kq2, kq2m = pc[16], pc[17], pc[18], pc[19]
    fi1, ki2, l1, l2, hl = pc[20], pc[21], pc[22], pc[23], pc[24]
    plim1, plim2 = pc[25], pc[26]
    mw1, mw2, lc1, lc2 = pc[27], pc[28], pc[29], pc[30]

    def accel(q1, q2, qd1, qd2, t1, t2, ux, uy, ax, ay, ab):
        c2 = math.cos(q2)
        s2 = math.sin(q2)
        c1 = math.cos(q1)
        s1 = math.sin(q1)
        c12 = c1 * c2 - s1 * s2
        s12 = s1 * c2 + c1 * s2
        m11 = a1c + (a2c + a3c * c2) * c2
        m12 = b1c + b2c * c2
        dm11 = -s2 * (a2c + 2.0 * a3c * c2) * kc
        dm12 = -b2c * s2 * kc
        g2 = w2lc2 * s12
        b1 = t1 - (dm11 * qd1 + dm12 * qd2) * qd2 - g1c * s1 - g2
        b2 = t2 + 0.5 * dm11 * qd1 * qd1 - g2
        if wet:
            un1 = ux * c1 + uy * s1
            r0 = x0 * qd1 - un1
            r1 = x1 * qd1 - un1
            r2 = x2 * qd1 - un1
            b1 += (fi1 * (ax * c1 + ay * s1)
                   - kq1 * (r0 * abs(r0) * x0 + r2 * abs(r2) * x2)
                   - kq1m * r1 * abs(r1) * x1)
            un2 = ux * c12 + uy * s12
            fi2 = ki2 * (ax * c12 + ay * s12)
            a = l1 * c2
            w = qd1 + qd2
            aq = a * qd1 - un2
            r0 = aq + y0 * w
            r1 = aq + y1 * w
            r2 = aq + y2 * w
            f0 = kq2 * r0 * abs(r0)
            f1 = kq2m * r1 * abs(r1)
            f2 = kq2 * r2 * abs(r2)
            fsum = f0 + f1 + f2
            fx = f0 * y0 + f1 * y1 + f2 * y2
            b1 += fi2 * (a * l2 + hl) - fsum * a - fx
            b2 += fi2 * hl - fx
        if ab != 0.0:  # the base's sway: -m_wet a_b at each link's centre
            fa2 = ab * mw2
            lever = l1 * c1 + lc2 * c12
            b1 -= ab * mw1 * lc1 * c1 + fa2 * lever
            b2 -= fa2 * lc2 * c12
        det = m11 * g22 - m12 * m12
        return (g22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det

    use_tde = lc[0] != 0.0
    nrl = lc[1] != 0.0
    c1g, c2g, k11, k12, k21, k22, k31, k32 = lc[2], lc[3], lc[4], lc[5], lc[6], lc[7], lc[8], \
        lc[9]
    al1, al2, de1, de2, ep1, ep2 = lc[10], lc[11], lc[12], lc[13], lc[14], lc[15]
    mb1, mb2, lim1, lim2 = lc[16], lc[17], lc[18], lc[19]
    fc, max_gap, lam = lc[20], lc[21], int(lc[22])
    paper = lc[23] != 0.0  # fin's inner segment s / delta (else s delta^(alpha - 1))
    lead = lc[24]  # latency compensation [s]
    h_lead = lc[25]  # TDE extrapolation [s] (tde_lead_time)
    # The reference preview (reference_lead_time) in plant steps, rounded as
    # loop.preview_steps (numba's round is Python's, half to even): rows of refc ahead.
    d1 = int(round(lc[26] / dt))
    d2 = int(round(lc[27] / dt))
    sl1 = de1 ** (al1 - 1.0)  # reaching_law.fin's slope inside the boundary layer
    sl2 = de2 ** (al2 - 1.0)
    step_q = 2.0 * math.pi / counts if counts > 0 else 0.0

    q1, q2, v1, v2 = q01, q02, 0.0, 0.0
    # TDE delay buffer of (tau, qdd) pairs: a ring whose slot ``head`` is the oldest.
    bt1 = [0.0] * lam
    bt2 = [0.0] * lam
    ba1 = [0.0] * lam
    ba2 = [0.0] * lam
    head = 0
    tp1 = tp2 = 0.0  # the applied torque TDE pairs next (tde.record_applied)
    qp1 = qp2 = 0.0  # the previous velocity sample
    acc1 = acc2 = 0.0
    hp1 = hp2 = 0.0  # the last measured raw H_hat (tde_lead_time)
    have_hp = False
    pairs = 0  # measured (tau, qdd) pairs since the restart (tde.measured: pairs >= lam)
    t_prev = -1.0
    started = False
    tau1 = tau2 = 0.0
    s1v = s2v = 0.0
    sum1 = sum2 = 0.0
    # Commands in flight for the latency: a FIFO ring of (apply at step, tau1, tau2).
    cap = lag // every + 2
    pk = [0] * cap
    p1q = [0.0] * cap
    p2q = [0.0] * cap
    p_head = 0
    p_len = 0
    # Figures of the run.
    e01 = e02 = 0.0
    crossed1 = crossed2 = False
    stats[ST_TAU_MIN] = stats[ST_TAU_MIN + 1] = math.inf
    stats[ST_TAU_MAX] = stats[ST_TAU_MAX + 1] = -math.inf
    stats[ST_DIVERGED] = -1.0
    h = 0.5 * dt
    d6 = dt / 6.0
    for kk in range(n):
        t = kk * dt
        rr = ref[kk]
        p1, p2 = rr[0], rr[1]
        if kk % every == 0:
            m1, m2 = q1, q2
            if counts > 0:
                m1 = round(m1 / step_q) * step_q
                m2 = round(m2 / step_q) * step_q
            use_measured = measured_torque and kk > 0
            me1 = sum1 / every
            me2 = sum2 / every
            sum1 = sum2 = 0.0
            # TDE (core.tde.TimeDelayEstimator): restart at the first sample or after a gap.
            gap = t - t_prev
            if not started or gap > max_gap:
                for j in range(lam):
                    bt1[j] = tp1
                    bt2[j] = tp2
                    ba1[j] = 0.0
                    ba2[j] = 0.0
                head = 0
                acc1 = acc2 = 0.0
                started = True
                have_hp = False
                pairs = 0
            else:
                raw1 = (v1 - qp1) / gap
                raw2 = (v2 - qp2) / gap
                if fc > 0.0:
                    g = 1.0 - math.exp(-2.0 * math.pi * fc * gap)
                    acc1 = acc1 + g * (raw1 - acc1)
                    acc2 = acc2 + g * (raw2 - acc2)
                else:
                    acc1 = raw1
                    acc2 = raw2
                bt1[head] = me1 if use_measured else tp1
                bt2[head] = me2 if use_measured else tp2
                ba1[head] = acc1
                ba2[head] = acc2
                head = (head + 1) % lam
                pairs += 1
            qp1 = v1
            qp2 = v2
            t_prev = t
            h1 = bt1[head] - mb1 * ba1[head]
            h2 = bt2[head] - mb2 * ba2[head]
            if pairs >= lam:  # a measured H_hat: carried ahead along its last two's slope
                raw_h1 = h1
                raw_h2 = h2
                if h_lead > 0.0 and have_hp:
                    h1 = h1 + h_lead * (h1 - hp1) / gap
                    h2 = h2 + h_lead * (h2 - hp2) / gap
                hp1 = raw_h1
                hp2 = raw_h2
                have_hp = True
            else:
                have_hp = False
            # The law (core.sliding_mode.SlidingModeController.step), joint by joint, on
            # the reference it gets: refc (``ref`` itself with neither a lead nor a
            # preview), joint i's d_i rows ahead.
            r1 = refc[kk + d1]
            r2 = refc[kk + d2]
            cp1, cp2, cv1, cv2, ca1, ca2 = r1[0], r2[1], r1[2], r2[3], r1[4], r2[5]
            w1, w2 = v1, v2
            if lead > 0.0:  # the state predicted to t + lead
                m1 = m1 + v1 * lead + 0.5 * acc1 * lead * lead
                m2 = m2 + v2 * lead + 0.5 * acc2 * lead * lead
                w1 = v1 + acc1 * lead
                w2 = v2 + acc2 * lead
            e1 = cp1 - m1
            ed1 = cv1 - w1
            s1v = c1g * e1 + ed1
            e2 = cp2 - m2
            ed2 = cv2 - w2
            s2v = c2g * e2 + ed2
            if nrl:
                a = abs(s1v)
                if a > de1:
                    f = math.copysign(a ** al1, s1v)
                else:
                    f = s1v / de1 if paper else s1v * sl1
                r1 = k11 * f + k21 * math.tanh(s1v) + k31 * s1v
                a = abs(s2v)
                if a > de2:
                    f = math.copysign(a ** al2, s2v)
                else:
                    f = s2v / de2 if paper else s2v * sl2
                r2 = k12 * f + k22 * math.tanh(s2v) + k32 * s2v
            else:
                r1 = ep1 * (1.0 if s1v > 0.0 else -1.0 if s1v < 0.0 else 0.0) + k31 * s1v
                r2 = ep2 * (1.0 if s2v > 0.0 else -1.0 if s2v < 0.0 else 0.0) + k32 * s2v
            u1 = ca1 + c1g * ed1 + r1
            u2 = ca2 + c2g * ed2 + r2
            cmd1 = mb1 * u1 + h1 if use_tde else mb1 * u1
            cmd2 = mb2 * u2 + h2 if use_tde else mb2 * u2
            o1 = min(max(cmd1, -lim1), lim1)
            o2 = min(max(cmd2, -lim2), lim2)
            if o1 != cmd1:
                stats[ST_SAT] += 1.0
            if o2 != cmd2:
                stats[ST_SAT + 1] += 1.0
            tp1 = o1
            tp2 = o2
            if lag > 0:
                j = (p_head + p_len) % cap
                pk[j] = kk + lag
                p1q[j] = o1
                p2q[j] = o2
                p_len += 1
            else:
                tau1 = o1
                tau2 = o2
        while p_len > 0 and pk[p_head] <= kk:
            tau1 = p1q[p_head]
            tau2 = p2q[p_head]
            p_head = (p_head + 1) % cap
            p_len -= 1
        u1 = min(max(tau1, -plim1), plim1)
        u2 = min(max(tau2, -plim2), plim2)
        sum1 += u1
        sum2 += u2
        if record:
            row = rows[kk]
            row[0] = t
            row[1] = p1
            row[2] = p2
            row[3] = q1
            row[4] = q2
            row[5] = u1
            row[6] = u2
            row[7] = s1v
            row[8] = s2v
        # The figures (core.metrics), e = q_r - q at the plant rate.
        e1 = p1 - q1
        e2 = p2 - q2
        if kk == 0:
            e01 = e1
            e02 = e2
        if kk >= from_k:
            stats[ST_SUM_E2] += e1 * e1
            stats[ST_SUM_E2 + 1] += e2 * e2
            stats[ST_N_RMSE] += 1.0
        if kk >= steady_k:
            stats[ST_SUM_ABS_E_SS] += abs(e1)
            stats[ST_SUM_ABS_E_SS + 1] += abs(e2)
            stats[ST_TAU_MIN] = min(stats[ST_TAU_MIN], u1)
            stats[ST_TAU_MIN + 1] = min(stats[ST_TAU_MIN + 1], u2)
            stats[ST_TAU_MAX] = max(stats[ST_TAU_MAX], u1)
            stats[ST_TAU_MAX + 1] = max(stats[ST_TAU_MAX + 1], u2)
            stats[ST_N_SS] += 1.0
        sg1 = -1.0 if e01 < 0.0 else 1.0
        sg2 = -1.0 if e02 < 0.0 else 1.0
        if sg1 * e1 <= 0.0:
            crossed1 = True
        if crossed1:
            stats[ST_OVERSHOOT] = max(stats[ST_OVERSHOOT], -sg1 * e1)
        if sg2 * e2 <= 0.0:
            crossed2 = True
        if crossed2:
            stats[ST_OVERSHOOT + 1] = max(stats[ST_OVERSHOOT + 1], -sg2 * e2)
        # RK4 (UnderwaterArm.step_applied), the waves at t, t + dt / 2 and t + dt.
        i = 2 * kk
        ka1, kb1 = accel(q1, q2, v1, v2, u1, u2, wave[0][i], wave[1][i], wave[2][i],
                         wave[3][i], wave[4][i])
        k2v1 = v1 + h * ka1
        k2v2 = v2 + h * kb1
        wa, wb, wc, wd = wave[0][i + 1], wave[1][i + 1], wave[2][i + 1], wave[3][i + 1]
        we = wave[4][i + 1]
        ka2, kb2 = accel(q1 + h * v1, q2 + h * v2, k2v1, k2v2, u1, u2, wa, wb, wc, wd, we)
        k3v1 = v1 + h * ka2
        k3v2 = v2 + h * kb2
        ka3, kb3 = accel(q1 + h * k2v1, q2 + h * k2v2, k3v1, k3v2, u1, u2, wa, wb, wc, wd,
                         we)
        k4v1 = v1 + dt * ka3
        k4v2 = v2 + dt * kb3
        ka4, kb4 = accel(q1 + dt * k3v1, q2 + dt * k3v2, k4v1, k4v2, u1, u2, wave[0][i + 2],
                         wave[1][i + 2], wave[2][i + 2], wave[3][i + 2], wave[4][i + 2])
        nq1 = q1 + d6 * (v1 + 2.0 * k2v1 + 2.0 * k3v1 + k4v1)
        nq2 = q2 + d6 * (v2 + 2.0 * k2v2 + 2.0 * k3v2 + k4v2)
        v1 = v1 + d6 * (ka1 + 2.0 * ka2 + 2.0 * ka3 + ka4)
        v2 = v2 + d6 * (kb1 + 2.0 * kb2 + 2.0 * kb3 + kb4)
        q1 = nq1
        q2 = nq2
        if not math.isfinite(v1 + v2):
            stats[ST_DIVERGED] = float(kk)
            return
    return


@compiled(parallel=True)
def run_many(pcs, lcs, ref, refcs, lead_idx, waves, field, q01, q02, n, dt, everys, lags,
             counts, measured, rows, record, from_k, steady_k, stats):
    """Run ``_loop`` once per row of ``pcs`` / ``lcs``, spread over the cores (``batch.py``).

    It lives beside ``_loop`` on purpose: numba's cache of a compiled function is keyed by
    its own file, and holds ``_loop`` compiled into it, so a copy in another module would
    keep running an old ``_loop`` after this file changed.
    """
    for r in prange(len(pcs)):
        _run_one(pcs, lcs, ref, refcs, lead_idx, waves, field, q01, q02, n, dt, everys, lags,
                 counts, measured, rows, record, from_k, steady_k, stats, r)


@compiled()
def _run_one(pcs, lcs, ref, refcs, lead_idx, waves, field, q01, q02, n, dt, everys, lags,
             counts, measured, rows, record, from_k, steady_k, stats, r):
    slot = r - r  # the type of r (prange's index may be unsigned)
    if record:
        slot = r
    _loop(pcs[r], lcs[r], ref, refcs[lead_idx[r]], waves[field[r]], q01, q02, n, dt,
          everys[r], lags[r], counts, measured[r], rows[slot], record, from_k, steady_k,
          stats[r])


def run(scenario: Scenario, law: Law, plant_dt: float = 0.001,
        control_period: Optional[float] = None, latency: float = 0.0,
        duration: Optional[float] = None, seed: Optional[int] = None,
        config: Optional[ControllerConfig] = None, quantise_counts: Optional[int] = None,
        arm_params: Optional[ArmParameters] = None,
        measured_torque: bool = False, fin_form: Optional[FinForm] = None) -> RunResult:
    """Run one law on the scenario; arguments and result as ``loop.simulate``."""
    n, arm, config, waves = prepare(scenario, law, plant_dt, duration, seed, config,
                                    arm_params, fin_form)
    every, lag, _ = timing_steps(plant_dt, control_period, latency, n * plant_dt)
    pc, lc = as_inputs(plant_vector(arm), law_vector(config))
    ref = reference_table(scenario.reference, n, plant_dt)
    refc = law_reference_table(scenario.reference, n, plant_dt, config.lead_time,
                               max(preview_steps(config, plant_dt)), ref)
    wave = wave_table(waves, n, arm.sway)
    rows = np.zeros((n, 9)) if JIT else [[0.0] * 9 for _ in range(n)]
    stats = np.zeros(N_STATS) if JIT else [0.0] * N_STATS
    _loop(pc, lc, ref, refc, wave, float(scenario.q0[0]), float(scenario.q0[1]), n, plant_dt,
          every, lag, int(quantise_counts or 0), bool(measured_torque), rows, True, 0,
          n, stats)
    if stats[ST_DIVERGED] >= 0.0:
        t = stats[ST_DIVERGED] * plant_dt
        raise FloatingPointError(f'{law.value}: the simulation diverged at t={t:.3f} s')
    return RunResult.from_rows(law, rows, config)


def warm_up() -> None:
    """Compile (or load from numba's cache) the loops, so that no timing includes it."""
    run(setpoint_scenario(), Law.TDE_NRLSMC, duration=0.01)
    run(tracking_scenario(), Law.TDE_NRLSMC, duration=0.01)


__all__: Sequence[str] = ('JIT', 'run', 'Stats', 'warm_up')
