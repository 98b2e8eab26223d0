"""The study's fast engines: ``loop.simulate`` run as one compiled loop, one run or many.

There is one implementation of the law and one of the plant.  ``_loop`` calls the very
functions the controller node and the mock run: ``core.tde``'s ``take_sample`` and
``estimate``, ``core.sliding_mode.law_command`` and ``apply_torque`` (with
``core.reaching_law``'s terms), and ``mock.plant.rk4_step`` (``joint_acceleration``).  What
is this module's own is the loop around them: the wave table built once up front, the
reference the law gets sampled once up front (``core.sliding_mode.law_leads``, the rule the
controller on the vehicle uses), the link's rate and latency, and the figures of a run.
``loop.simulate`` runs the same functions through the controller's and the plant's classes;
``test_engine.py`` holds the two equal.

With numba installed (``pip install .[study]``) the shared functions are registered as
jitable and ``_loop`` is compiled on first use and cached, which is what makes a run 150x
real time and more; without numba, or with ``UWMANIP_NO_JIT=1``, the same source runs as
plain Python.  ``batch.py`` runs it over many runs at once, in parallel across the cores.
numba's cache knows only the file of the function it compiled, so the cache lives in a
directory named after a hash of every source compiled into the loop.

The controller half of the loop still sees only measured q, qd, the sample time and its own
(or the measured) applied torques: the plant's constants are used by the plant half only.
"""

import hashlib
import inspect
import math
import os
from typing import Optional, Sequence

import numpy as np

from uwmanip_control.core import reaching_law, tde
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import (apply_torque, ControllerConfig, Law,
                                               law_command, law_constants, law_leads)
from uwmanip_control.core.trajectory import HoldProfile, previewed, sine_joint, \
    SineProfile
from uwmanip_control.study.loop import prepare, RunResult, timing_steps
from uwmanip_control.study.scenarios import Scenario, setpoint_scenario, tracking_scenario
from uwmanip_driver.mock import plant
from uwmanip_driver.mock.plant import ArmParameters, quantise, rk4_step
from uwmanip_driver.mock.waves import SwayField, WaveField

# The functions ``_loop`` compiles in, from the modules the node and the mock run.
SHARED = (reaching_law.sign, reaching_law.sign_reaching, reaching_law.fin_value,
          reaching_law.nrl_term, tde.restart, tde.new_memory, tde.take_sample, tde.estimate,
          law_command, apply_torque, sine_joint, plant.joint_acceleration, rk4_step, quantise)

try:  # numba is optional: the same source runs as plain Python without it
    if os.environ.get('UWMANIP_NO_JIT', '') not in ('', '0'):
        raise ImportError('UWMANIP_NO_JIT is set')
    import numba
    from numba.extending import register_jitable
except ImportError:
    numba = None
prange = numba.prange if numba is not None else range


def _sources_hash() -> str:
    """Return a short hash of every source file compiled into ``_loop``."""
    files = sorted({inspect.getsourcefile(fn) for fn in SHARED} | {__file__})
    digest = hashlib.sha256()
    for name in files:
        with open(name, 'rb') as f:
            digest.update(f.read())
    return digest.hexdigest()[:16]


if numba is not None:
    for _fn in SHARED:
        register_jitable(_fn)
    _base = numba.config.CACHE_DIR or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache'),
        'uwmanip', 'numba')
    numba.config.CACHE_DIR = os.path.join(_base, _sources_hash())

JIT = numba is not None  # True: the loops below are compiled
N_STATS = 15  # the per-run figures ``_loop`` accumulates, see ``Stats``


def compiled(parallel: bool = False):
    """Compile a function with numba (cached, releasing the GIL), or leave it as it is."""
    def wrap(fn):
        if numba is None:
            return fn
        return numba.njit(cache=True, nogil=True, parallel=parallel)(fn)
    return wrap


def records(items: Sequence):
    """Return NamedTuples of floats and float tuples as ``_loop`` reads them.

    Compiled: one record array with the NamedTuple's fields (a tuple field becomes a
    sub-array); as plain Python: the NamedTuples themselves.
    """
    if not JIT:
        return list(items)
    first = items[0]
    dtype = np.dtype([(name, np.float64, (len(value),)) if isinstance(value, tuple)
                      else (name, np.float64) for name, value in zip(first._fields, first)])
    out = np.zeros(len(items), dtype=dtype)
    for r, item in enumerate(items):
        for name, value in zip(item._fields, item):
            out[r][name] = value
    return out


def law_record(cfg: ControllerConfig):
    """Return a two-joint law's constants as ``_loop`` reads them (a NamedTuple or a record)."""
    if cfg.n_joints != 2:
        raise ValueError('the fast engines run two joints')
    return law_constants(cfg)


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
def _sine_table(amp, w, ph, off, leads, n, dt, out):
    """``SineProfile.sample`` of joint i at t = k dt + leads[i], by its own ``sine_joint``."""
    for k in range(n):
        for i in range(2):
            p, v, a = sine_joint(amp[i], w[i], ph[i], off[i], k * dt + leads[i])
            out[0, k, i] = p
            out[1, k, i] = v
            out[2, k, i] = a


def reference_table(reference, n: int, dt: float, leads: Sequence[float] = (0.0, 0.0)):
    """Sample ``reference`` for k < n: [positions, velocities, accelerations][k][joint].

    Joint i at t = k dt + leads[i] [s] (``law_leads``: the reference the law gets), each
    time computed as the controller's loop computes it, so the floats are the same.
    """
    leads = tuple(float(x) for x in leads)
    if JIT and isinstance(reference, SineProfile) and len(reference.amplitude) == 2:
        out = np.empty((3, n, 2))
        _sine_table(*(np.asarray(x, dtype=np.float64) for x in (
            reference.amplitude, reference.frequency, reference.phase, reference.offset,
            leads)), n, dt, out)
        return out
    if isinstance(reference, HoldProfile):
        row = [float(reference.position[0]), float(reference.position[1])]
        table = [[row] * n, [[0.0, 0.0]] * n, [[0.0, 0.0]] * n]
        return np.asarray(table, dtype=np.float64) if JIT else table
    table = [[], [], []]
    for k in range(n):
        t = k * dt
        point = previewed(reference.sample, t, leads)
        for part in range(3):
            table[part].append(list(point[part]))
    return np.asarray(table, dtype=np.float64).reshape(3, n, 2) if JIT else table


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
def _loop(pk, g, ref, refc, wave, q01, q02, n, dt, every, lag, counts, measured_torque,
          rows, record, from_k, steady_k, stats):
    """Advance one run n plant steps; write rows if ``record``; accumulate ``stats``.

    pk: the plant's ``PlantConstants``, g: the law's ``LawConstants`` (each a NamedTuple, or
    a record of the same fields); ref: ``reference_table`` at the plant's times, refc: the
    reference the law gets (``law_leads`` ahead); wave: ``wave_table``; rows[k] gets
    (t, p1, p2, q1, q2, tau1, tau2, s1, s2) as ``loop.simulate`` records them.
    """
    m = tde.new_memory(2, int(g.delay_samples), (0.0, 0.0))
    q = [0.0, 0.0]  # the measured state the controller gets
    qd = [0.0, 0.0]
    me = [0.0, 0.0]  # the torque applied over the last interval (measured_torque)
    h_hat = [0.0, 0.0]
    cmd = [0.0, 0.0]
    e = [0.0, 0.0]
    ed = [0.0, 0.0]
    s = [0.0, 0.0]
    out = [0.0, 0.0]
    low = [-math.inf, -math.inf]  # no soft-limit band in the study
    high = [math.inf, math.inf]
    q1, q2, v1, v2 = q01, q02, 0.0, 0.0
    tau1 = tau2 = 0.0
    s1v = s2v = 0.0
    sum1 = sum2 = 0.0
    # Commands in flight for the latency: a FIFO ring of (apply at step, tau1, tau2).
    cap = lag // every + 2
    pk_at = [0] * cap
    p1q = [0.0] * cap
    p2q = [0.0] * cap
    p_head = 0
    p_len = 0
    plim1 = pk.lim1
    plim2 = pk.lim2
    # Figures of the run.
    e01 = e02 = 0.0
    crossed1 = crossed2 = False
    stats[ST_TAU_MIN] = stats[ST_TAU_MIN + 1] = math.inf
    stats[ST_TAU_MAX] = stats[ST_TAU_MAX + 1] = -math.inf
    stats[ST_DIVERGED] = -1.0
    for kk in range(n):
        t = kk * dt
        p1, p2 = ref[0][kk][0], ref[0][kk][1]
        if kk % every == 0:
            q[0] = q1
            q[1] = q2
            if counts > 0:
                q[0] = quantise(q1, counts)
                q[1] = quantise(q2, counts)
            qd[0] = v1
            qd[1] = v2
            me[0] = sum1 / every
            me[1] = sum2 / every
            sum1 = sum2 = 0.0
            # The controller's step (core.sliding_mode.SlidingModeController.step).
            tde.take_sample(m, t, qd, me, measured_torque and kk > 0, g.max_gap,
                            g.accel_cutoff_hz)
            tde.estimate(m, g.mbar, g.tde_lead_time, h_hat)
            law_command(g, m, q, qd, refc[0][kk], refc[1][kk], refc[2][kk], h_hat, cmd, e,
                        ed, s)
            clipped = apply_torque(g, m, cmd, low, high, out)
            if clipped & 1:
                stats[ST_SAT] += 1.0
            if clipped & 2:
                stats[ST_SAT + 1] += 1.0
            s1v = s[0]
            s2v = s[1]
            if lag > 0:
                j = (p_head + p_len) % cap
                pk_at[j] = kk + lag
                p1q[j] = out[0]
                p2q[j] = out[1]
                p_len += 1
            else:
                tau1 = out[0]
                tau2 = out[1]
        while p_len > 0 and pk_at[p_head] <= kk:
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
        # The plant's step (UnderwaterArm.step_applied), the flow at t, t + dt / 2, t + dt.
        i = 2 * kk
        q1, q2, v1, v2 = rk4_step(
            pk, q1, q2, v1, v2, u1, u2,
            (wave[0][i], wave[1][i], wave[2][i], wave[3][i], wave[4][i]),
            (wave[0][i + 1], wave[1][i + 1], wave[2][i + 1], wave[3][i + 1], wave[4][i + 1]),
            (wave[0][i + 2], wave[1][i + 2], wave[2][i + 2], wave[3][i + 2], wave[4][i + 2]),
            dt)
        if not math.isfinite(v1 + v2):
            stats[ST_DIVERGED] = float(kk)
            return
    return


@compiled(parallel=True)
def run_many(pks, gs, ref, refcs, lead_idx, waves, field, q01, q02, n, dt, everys, lags,
             counts, measured, rows, record, from_k, steady_k, stats):
    """Run ``_loop`` once per entry of ``pks`` / ``gs``, spread over the cores (``batch.py``).

    It lives beside ``_loop`` on purpose: numba's cache of a compiled function is keyed by
    its own file, and holds ``_loop`` compiled into it, so a copy in another module would
    keep running an old ``_loop`` after this file changed.
    """
    for r in prange(len(pks)):
        _run_one(pks, gs, ref, refcs, lead_idx, waves, field, q01, q02, n, dt, everys, lags,
                 counts, measured, rows, record, from_k, steady_k, stats, r)


@compiled()
def _run_one(pks, gs, ref, refcs, lead_idx, waves, field, q01, q02, n, dt, everys, lags,
             counts, measured, rows, record, from_k, steady_k, stats, r):
    slot = r - r  # the type of r (prange's index may be unsigned)
    if record:
        slot = r
    _loop(pks[r], gs[r], ref, refcs[lead_idx[r]], waves[field[r]], q01, q02, n, dt,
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
    pk = records([arm.constants])[0]
    g = records([law_record(config)])[0]
    ref = reference_table(scenario.reference, n, plant_dt)
    leads = law_leads(config)
    refc = reference_table(scenario.reference, n, plant_dt, leads) if any(leads) else ref
    wave = wave_table(waves, n, arm.sway)
    rows = np.zeros((n, 9)) if JIT else [[0.0] * 9 for _ in range(n)]
    stats = np.zeros(N_STATS) if JIT else [0.0] * N_STATS
    _loop(pk, g, ref, refc, wave, float(scenario.q0[0]), float(scenario.q0[1]), n, plant_dt,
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
