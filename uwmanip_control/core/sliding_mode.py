"""SMC, NRLSMC, TDE-SMC and TDE-NRLSMC (paper Eq. 5-11) for n joints.  Pure Python.

The controller sees only what the real arm gives: measured q [rad] and qd [rad/s], the sample
time t [s] and its own past torques.  Each law computes

    tau = Mbar (qdd_r + c e_dot + reaching(s)) [+ H_hat]          (Eq. 8 and 11)

with e = q_r - q, e_dot = qd_r - qd (Eq. 3), s = c e + e_dot (Eq. 4), H_hat from time-delay
estimation (Eq. 7, ``tde.py``) for the TDE laws, and reaching(s) from ``reaching_law.py``:

    smc, tde_smc:       epsilon sgn(s) + k3 s                         (Eq. 8, k = k3)
    nrlsmc, tde_nrlsmc: k1 fin(s, alpha, delta) + k2 tanh(s) + k3 s   (Eq. 9-11)

with fin's inner segment in the form ``fin_form`` chooses (``reaching_law.FinForm``).

The command is saturated per joint to ``torque_limits`` and the *applied* torque is what the
TDE buffers remember.  The arithmetic of a step is written once, as plain functions
(``tde``'s, ``law_command``, ``apply_torque``): the controller node runs them as they are and
the study's engine compiles the same source with numba.  The sample period comes from the
time stamps, so the same code runs at 1 kHz and at the ~60 Hz of a 9600 bps link.

Bumpless changes: when the law or any gain changes, the first new command is offset to equal
the last applied torque, and the offset decays as exp(-(t - t_switch) / blend_time).  The
torque step at a switch is then no larger than an ordinary sample-to-sample change.  The TDE
buffers are kept up to date under every law, so a switch into a TDE law starts from a current
estimate.
"""

from dataclasses import dataclass, field, replace
import enum
import math
from typing import Any, List, Mapping, NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core import hardware, reaching_law, tde
from uwmanip_control.core.params import ParamSpec, validate
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.validation import ParameterError


class Law(str, enum.Enum):
    """Control laws, by their parameter value."""

    SMC = 'smc'
    NRLSMC = 'nrlsmc'
    TDE_SMC = 'tde_smc'
    TDE_NRLSMC = 'tde_nrlsmc'

    @property
    def uses_tde(self) -> bool:
        return self in (Law.TDE_SMC, Law.TDE_NRLSMC)

    @property
    def uses_nrl(self) -> bool:
        return self in (Law.NRLSMC, Law.TDE_NRLSMC)

    @property
    def label(self) -> str:
        """Name as printed in the paper's tables."""
        return {'smc': 'SMC', 'nrlsmc': 'NRLSMC', 'tde_smc': 'TDE-SMC',
                'tde_nrlsmc': 'TDE-NRLSMC'}[self.value]

    @staticmethod
    def parse(value: str) -> 'Law':
        try:
            return Law(value)
        except ValueError:
            raise ParameterError('law', value, 'one of ' + ', '.join(x.value for x in Law)) \
                from None


PEAKS = hardware.PEAK_TORQUE_NM


def _gain(name, default, description, units, low=0.0, high=math.inf, low_open=True,
          high_open=False) -> ParamSpec:
    return ParamSpec(name, default, description, units, low, high, per_joint=True,
                     low_open=low_open, high_open=high_open)


# The law's parameters: the one place of each one's default, units, range and meaning.
# ``ControllerConfig`` is validated by them; the controller node declares them (with its own,
# ``supervision.controller_params``); doc/nodes.md's tables are made from them.
LAW_SPECS = [
    ParamSpec('law', Law.TDE_NRLSMC.value, 'control law', choices=tuple(x.value for x in Law)),
    _gain('c', 5.0, 'sliding-surface slope c', '1/s'),
    _gain('k1', 3.0, 'NRL power-term gain k1', 'rad/s^2'),
    _gain('k2', 6.0, 'NRL tanh-term gain k2', 'rad/s^2'),
    _gain('k3', 0.0, 'linear reaching gain k3 (k in the paper)', '1/s^2', low_open=False),
    _gain('alpha', 0.5, 'exponent of fin', '-'),
    _gain('delta', 0.01, 'boundary layer of fin', 'rad/s', high=1.0, high_open=True),
    ParamSpec('lead_time', 0.0, 'latency compensation, 0 = off: the law acts on q, qd '
              'predicted this far past the sample with the TDE acceleration estimate, and on '
              'the reference this far ahead', 's', 0.0, 1.0),
    ParamSpec('tde_lead_time', 0.0, 'TDE extrapolation, 0 = off: the law adds the TDE '
              'estimate carried this far ahead along its slope over the last sample (about '
              'latency + one sample on a slow link)', 's', 0.0, 1.0),
    _gain('reference_lead_time', 0.0, 'reference preview, 0 = off: the law follows the '
          'reference taken lead_time plus this far past the sample (feedforward: it makes '
          'up for the lag of the loop behind a slow reference; the check cannot see it)', 's',
          high=1.0, low_open=False),
    ParamSpec('fin_form', FinForm.PAPER.value, 'inner segment of fin, |s| <= delta: paper '
              '(s / delta, Eq. 10 as printed; slope 1/delta near s = 0) or continuous '
              '(s delta^(alpha-1), no jump at delta)', choices=tuple(x.value for x in FinForm)),
    _gain('epsilon', 5.0, 'sign-law gain (smc, tde_smc)', 'rad/s^2', low_open=False),
    _gain('mbar', [0.1, 0.05], 'TDE inertia Mbar (diagonal); the elbow below the 0.1 of '
          'Table 3, which the coupled loop cannot take with the elbow straight', 'kg m^2'),
    _gain('torque_limits', list(PEAKS), 'saturation per joint, at most the peak of its '
          'actuator, found by the joint name in the URDF (joint1 FHA-14C 28, joint2 FHA-11C '
          '11), else by position (joints beyond two take the smaller)', 'N m',
          high=max(PEAKS)),
    ParamSpec('delay_samples', 1, 'TDE delay lambda', 'samples', 1, 1000),
    ParamSpec('accel_cutoff_hz', 0.0, 'low-pass cutoff of the TDE acceleration, 0 = off', 'Hz',
              0.0, 10000.0),
    ParamSpec('max_gap', 0.1, 'a sample interval longer than this restarts TDE', 's', 0.001,
              10.0),
    ParamSpec('blend_time', 0.2, 'time constant of the bumpless transfer on law/gain changes, '
              'and the shortest join of the reference onto a stream', 's', 0.0, 10.0),
]
LAW_SPEC = {spec.name: spec for spec in LAW_SPECS}
PER_JOINT = tuple(spec.name for spec in LAW_SPECS if spec.per_joint)  # the per-joint gains


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits, per joint.  Defaults: the paper's Table 3 (epsilon = 5), but one.

    The elbow's Mbar is 0.05, not 0.1: with the elbow straight the coupled TDE loop needs it
    (``core.stability`` rule 5).  Each field's units and range are its spec's (``LAW_SPECS``,
    doc/nodes.md's controller table); ``validated`` checks them there, once per config.

    fin_form: the inner segment of fin, ``reaching_law.FinForm`` (paper: s / delta;
    continuous: s delta^(alpha - 1)).
    lead_time: latency compensation [s], 0 = off: the law acts on q and qd
    predicted this far past the sample with TDE's own acceleration estimate
    (q + qd L + qdd L^2 / 2, qd + qdd L), and the caller gives it the reference at t + L.
    tde_lead_time: TDE extrapolation [s], 0 = off: the law adds
    H_hat + T (H_hat_k - H_hat_{k-1}) / dt_k, the estimate carried linearly from its last
    two measured samples to when the torque acts (about latency + one sample on a slow
    link).  Not from the restart's H_hat = tau0, nor across a config change.
    reference_lead_time: reference preview [s] per joint, 0 = off: the caller
    gives joint i the reference taken lead_time + reference_lead_time_i past the sample.
    The law itself does not use it: it is feedforward, outside the feedback loop (the
    discrete-time check, linearised at rest, cannot see it), and it makes up for the
    closed loop's lag behind a reference that changes slowly against it.
    """

    law: Law = Law.TDE_NRLSMC
    c: Tuple[float, ...] = (5.0, 5.0)
    k1: Tuple[float, ...] = (3.0, 3.0)
    k2: Tuple[float, ...] = (6.0, 6.0)
    k3: Tuple[float, ...] = (0.0, 0.0)
    alpha: Tuple[float, ...] = (0.5, 0.5)
    delta: Tuple[float, ...] = (0.01, 0.01)
    epsilon: Tuple[float, ...] = (5.0, 5.0)
    mbar: Tuple[float, ...] = (0.1, 0.05)  # Table 3 has 0.1: see doc/controller.md, "Mbar"
    torque_limits: Tuple[float, ...] = hardware.PEAK_TORQUE_NM
    delay_samples: int = 1
    accel_cutoff_hz: float = 0.0
    max_gap: float = 0.1
    blend_time: float = 0.2
    fin_form: FinForm = FinForm.PAPER
    lead_time: float = 0.0
    tde_lead_time: float = 0.0
    reference_lead_time: Tuple[float, ...] = (0.0, 0.0)
    n_joints: int = field(default=2)
    checked: bool = field(default=False, compare=False, repr=False)  # validated already

    @staticmethod
    def create(n_joints: int = 2, **values) -> 'ControllerConfig':
        """Build and validate a config; scalars broadcast to every joint."""
        base = ControllerConfig(n_joints=n_joints)
        if n_joints != 2:
            defaults = {name: (getattr(base, name)[0],) * n_joints for name in PER_JOINT}
            defaults['torque_limits'] = (hardware.PEAK_TORQUE_NM[1],) * n_joints
            base = replace(base, **defaults)
        return base.updated(**values)

    def updated(self, **values) -> 'ControllerConfig':
        """Return a validated copy with some fields changed."""
        for name, value in values.items():
            if name not in LAW_SPEC:
                raise ParameterError(name, value, 'a known controller parameter: '
                                                  + ', '.join(sorted(LAW_SPEC)))
        return replace(self, checked=False, **values).validated()

    def validated(self) -> 'ControllerConfig':
        """Check every field against its spec, once; return a copy with canonical types."""
        if self.checked:
            return self
        n = self.n_joints
        if isinstance(n, bool) or not (isinstance(n, int) and n >= 1):
            raise ParameterError('n_joints', n, 'an integer >= 1')
        vals = {spec.name: validate(spec, getattr(self, spec.name), n) for spec in LAW_SPECS}
        vals['law'] = Law(vals['law'])
        vals['fin_form'] = FinForm(vals['fin_form'])
        return replace(self, checked=True, **vals)

    @staticmethod
    def from_valid(n_joints: int, values: Mapping[str, Any]) -> 'ControllerConfig':
        """Build from values ``LAW_SPECS`` have already validated (canonical), not again."""
        out = {name: values[name] for name in LAW_SPEC}
        out['law'] = Law(out['law'])
        out['fin_form'] = FinForm(out['fin_form'])
        return ControllerConfig(n_joints=n_joints, checked=True, **out)


class SampleRejected(ValueError):
    """A feedback sample that the controller cannot use (time not increasing, wrong size)."""


@dataclass
class ControlOutput:
    """One control step.  All lists are per joint.

    tau_command: unsaturated law output [N m]; tau: applied (saturated) torque [N m];
    e [rad], e_dot [rad/s], s [rad/s]; h_hat: TDE estimate [N m] (computed under every law,
    extrapolated by ``tde_lead_time`` when that is on);
    saturated: per-joint flag; restarted: True when this sample restarted the TDE.
    """

    t: float
    tau_command: List[float]
    tau: List[float]
    e: List[float]
    e_dot: List[float]
    s: List[float]
    h_hat: List[float]
    saturated: List[bool]
    restarted: bool


class LawConstants(NamedTuple):
    """A ``ControllerConfig`` as the control step reads it: floats and per-joint tuples.

    use_tde, nrl, paper: 1.0 or 0.0 (the law uses TDE; the NRL reaching law, else the sign
    law; fin's paper form); the rest are the config's fields of the same names.  The study
    keeps the same fields in a record array (``study.engine.records``).
    """

    use_tde: float
    nrl: float
    paper: float
    c: Tuple[float, ...]
    k1: Tuple[float, ...]
    k2: Tuple[float, ...]
    k3: Tuple[float, ...]
    alpha: Tuple[float, ...]
    delta: Tuple[float, ...]
    epsilon: Tuple[float, ...]
    mbar: Tuple[float, ...]
    torque_limits: Tuple[float, ...]
    delay_samples: float
    accel_cutoff_hz: float
    max_gap: float
    lead_time: float
    tde_lead_time: float


LAW_PER_JOINT = tuple(name for name in PER_JOINT if name != 'reference_lead_time')


def law_constants(cfg: ControllerConfig) -> LawConstants:
    """Return the constants of a validated config."""
    return LawConstants(
        use_tde=1.0 if cfg.law.uses_tde else 0.0, nrl=1.0 if cfg.law.uses_nrl else 0.0,
        paper=1.0 if cfg.fin_form is FinForm.PAPER else 0.0,
        **{name: tuple(float(x) for x in getattr(cfg, name)) for name in LAW_PER_JOINT},
        delay_samples=float(cfg.delay_samples), accel_cutoff_hz=cfg.accel_cutoff_hz,
        max_gap=cfg.max_gap, lead_time=cfg.lead_time, tde_lead_time=cfg.tde_lead_time)


def law_leads(cfg: ControllerConfig) -> Tuple[float, ...]:
    """How far past the sample [s] joint i's reference is taken: lead_time + its preview.

    The one rule of the latency compensation and the reference preview, for the controller
    on the vehicle and every study engine alike.
    """
    return tuple(cfg.lead_time + r for r in cfg.reference_lead_time)


def law_command(g: LawConstants, m: tde.TdeMemory, q, qd, q_r, qd_r, qdd_r, h_hat, cmd, e,
                e_dot, s) -> None:
    """Write the law's unsaturated torque [N m] per joint into ``cmd`` (and e, e_dot, s).

    q [rad], qd [rad/s]: the measured state; q_r, qd_r, qdd_r: the reference the law gets;
    h_hat [N m]: ``tde.estimate``'s.  With ``lead_time`` L > 0 the law acts on the state
    predicted to t + L with TDE's acceleration (q + qd L + qdd L^2 / 2, qd + qdd L).
    Plain Python over sequences, so the study compiles the same source.
    """
    lead = g.lead_time
    use_tde = g.use_tde != 0.0
    nrl = g.nrl != 0.0
    paper = g.paper != 0.0
    for i in range(len(cmd)):
        qi = q[i]
        wi = qd[i]
        if lead > 0.0:
            a = m.acc[i]
            qi = qi + wi * lead + 0.5 * a * lead * lead
            wi = wi + a * lead
        ei = q_r[i] - qi
        edi = qd_r[i] - wi
        ci = g.c[i]
        si = ci * ei + edi
        if nrl:
            r = reaching_law.nrl_term(si, g.k1[i], g.k2[i], g.k3[i], g.alpha[i], g.delta[i],
                                      paper)
        else:
            r = reaching_law.sign_reaching(si, g.epsilon[i], g.k3[i])
        u = qdd_r[i] + ci * edi + r
        cmd[i] = g.mbar[i] * u + h_hat[i] if use_tde else g.mbar[i] * u
        e[i] = ei
        e_dot[i] = edi
        s[i] = si


def apply_torque(g: LawConstants, m: tde.TdeMemory, cmd, low, high, tau) -> int:
    """Saturate ``cmd`` to the torque limits, then into [low, high] [N m]; record it applied.

    Writes the torque into ``tau`` and TDE's memory (the torque the next pair takes);
    returns a bit mask of the joints whose torque differs from ``cmd`` (bit i: joint i).
    """
    clipped = 0
    for i in range(len(cmd)):
        lim = g.torque_limits[i]
        x = min(max(cmd[i], -lim), lim)
        x = min(max(x, low[i]), high[i])
        tau[i] = x
        m.tau_prev[i] = x
        if x != cmd[i]:
            clipped |= 1 << i
    return clipped


class SlidingModeController:
    """Event-driven controller: call ``step`` once per feedback sample.

    The arithmetic is ``tde``'s functions, ``law_command`` and ``apply_torque``; this class
    adds the checks of its inputs and the bumpless transfer across config changes.
    """

    def __init__(self, config: ControllerConfig = ControllerConfig()) -> None:
        self.config = config.validated()
        self.n = self.config.n_joints
        self.constants = law_constants(self.config)
        self.memory = tde.new_memory(self.n, self.config.delay_samples, [0.0] * self.n)
        self._blend_pending = False
        self._offset: List[float] = [0.0] * self.n
        self._t_switch = 0.0
        self._switched = False
        self._no_bounds = ([-math.inf] * self.n, [math.inf] * self.n)
        self.restarts = 0

    @property
    def switch_time(self) -> Optional[float]:
        """Sample time [s] at which the last law or gain change took effect (None: none)."""
        return self._t_switch if self._switched else None

    @property
    def tau_applied(self) -> List[float]:
        """The torque [N m] applied from the last sample on (TDE pairs it next)."""
        return list(self.memory.tau_prev)

    def raw_estimate(self) -> List[float]:
        """H_hat [N m] of the oldest buffered pair under the config's Mbar, not carried ahead.

        ``tde.estimate`` itself, with no extrapolation, on a scratch copy of what it updates.
        """
        m = self.memory
        scratch = m._replace(h_prev=list(m.h_prev), scalars=list(m.scalars))
        h = [0.0] * self.n
        tde.estimate(scratch, self.config.mbar, 0.0, h)
        return h

    def reset(self, tau0: Optional[Sequence[float]] = None) -> None:
        """Forget the past; the next sample restarts TDE from tau0 [N m] (default: last)."""
        tau = self.tau_applied if tau0 is None else [float(x) for x in tau0]
        if len(tau) != self.n:
            raise SampleRejected(f'tau0 has {len(tau)} values, expected {self.n}')
        self.memory = tde.new_memory(self.n, self.config.delay_samples, tau)
        self._offset = [0.0] * self.n
        self._blend_pending = False

    def set_config(self, config: ControllerConfig) -> None:
        """Apply a validated config at the next sample, bumplessly."""
        config = config.validated()
        if config.n_joints != self.n:
            raise ParameterError('n_joints', config.n_joints, f'{self.n} (fixed at start)')
        if config.delay_samples != self.config.delay_samples:
            self.memory = tde.resized(self.memory, config.delay_samples)
        if config != self.config:
            self._blend_pending = self.memory.scalars[tde.STARTED] != 0.0
            self.memory.scalars[tde.HAVE_H] = 0.0  # H_hat's slope across a change means nothing
        self.config = config
        self.constants = law_constants(config)

    def step(self, t: float, q: Sequence[float], qd: Sequence[float],
             q_r: Sequence[float], qd_r: Sequence[float], qdd_r: Sequence[float],
             tau_measured: Optional[Sequence[float]] = None,
             effort_bounds: Optional[Sequence[Tuple[float, float]]] = None) -> ControlOutput:
        """Compute the torque to apply from time t [s] until the next sample.

        ``tau_measured`` [N m]: optional torque the arm applied over the interval ending at
        t; TDE then pairs it with that interval's acceleration (``tde.py``).
        ``effort_bounds``: optional (low, high) [N m] per joint the saturated torque is
        clamped into (the soft-limit band); the clamped torque is what TDE pairs next.
        """
        n = self.n
        if len(q) != n or len(qd) != n or len(q_r) != n or len(qd_r) != n or len(qdd_r) != n:
            raise SampleRejected(f'expected {n} values in q, qd, q_r, qd_r, qdd_r')
        if tau_measured is not None and len(tau_measured) != n:
            raise SampleRejected(f'expected {n} values in tau_measured')
        m, g, cfg = self.memory, self.constants, self.config
        if m.scalars[tde.STARTED] != 0.0 and not t - m.scalars[tde.T_PREV] > 0.0:
            raise SampleRejected(f'sample time {t!r} does not follow {m.scalars[tde.T_PREV]!r}')
        kind = tde.take_sample(m, t, qd, m.tau_prev if tau_measured is None else tau_measured,
                               tau_measured is not None, g.max_gap, g.accel_cutoff_hz)
        if kind == tde.GAP:
            self.restarts += 1
            self._offset = [0.0] * n
        h_hat = [0.0] * n
        tde.estimate(m, g.mbar, g.tde_lead_time, h_hat)
        cmd, e, ed, s = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
        law_command(g, m, q, qd, q_r, qd_r, qdd_r, h_hat, cmd, e, ed, s)
        if self._blend_pending:
            self._blend_pending = False
            self._t_switch = t
            self._switched = True
            self._offset = [m.tau_prev[i] - cmd[i] for i in range(n)]
        if cfg.blend_time > 0.0 and any(self._offset):
            decay = math.exp(-(t - self._t_switch) / cfg.blend_time)
            if decay < 1e-6:
                self._offset = [0.0] * n
            else:
                cmd = [cmd[i] + self._offset[i] * decay for i in range(n)]
        if effort_bounds is None:
            low, high = self._no_bounds
        else:  # the soft-limit band (core.joint_limits)
            low, high = [b[0] for b in effort_bounds], [b[1] for b in effort_bounds]
        tau = [0.0] * n
        clipped = apply_torque(g, m, cmd, low, high, tau)
        sat = [bool(clipped >> i & 1) for i in range(n)]
        return ControlOutput(t, cmd, tau, e, ed, s, h_hat, sat, kind != tde.CONTINUED)
