"""Everything the controller node decides, as plain Python with the time passed in.  Pure.

``ControllerSupervisor`` owns the law (``SlidingModeController``) and guards it:

* feedback: each JointState's arrays are mapped to the ``joints`` order and checked
  (``JointSample``); stamps must increase; a sample that passes runs one law step.
* the watchdog (``tick``): joint_states silent for ``feedback_timeout`` -> stop commanding
  and reset the law; when samples come back the law restarts from the measured effort.
* the reference (``ReferenceTracker``): validated, extrapolated, held after
  ``reference_timeout``, and before the first point the arm's own position.
* settings changes: bumpless (the core's blend), a change of ``joints`` builds a new law.

Times: ``now`` is the node's steady clock [s] (watchdogs), ``stamp`` the message's stamp
[s] (the law's dt).  What the node should log comes back from ``drain_log``.
"""

from collections import deque
import math
from typing import Deque, Dict, List, NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core import hardware
from uwmanip_control.core.joint_limits import clamp_reference
from uwmanip_control.core.rejects import Rejected, RejectLog
from uwmanip_control.core.sliding_mode import ControlOutput, SampleRejected, SlidingModeController
from uwmanip_control.core.trajectory import per_joint_point
from uwmanip_control.supervision.controller_params import Settings
from uwmanip_control.supervision.feedback import FeedbackMonitor
from uwmanip_control.supervision.joint_map import JointMap
from uwmanip_control.supervision.reference import ReferenceTracker, Triple
from uwmanip_control.supervision.samples import JointSample, ReferencePoint

MAX_PERIODS = 100_000  # sample periods kept between two diagnostics reads
RECENT_REFERENCES = 8  # points remembered to drop the copy heard on the second subscription


class Step(NamedTuple):
    """One control step: the law's output, the reference and the sample it answered.

    p, v, a: the reference at the sample; q [rad], qd [rad/s]: the sample.  ``e`` and
    ``e_dot`` are the tracking error there, derived only when asked for (publishing).
    (The law's own e, in ``out``, is on the state it predicts ``lead_time`` ahead against
    the reference it previews; this one is what the arm tracks, as a bag analysis sees it.)
    """

    out: ControlOutput
    p: List[float]
    v: List[float]
    a: List[float]
    q: Sequence[float]
    qd: Sequence[float]

    @property
    def e(self) -> List[float]:
        """Return e = p - q [rad] per joint."""
        return [p - q for p, q in zip(self.p, self.q)]

    @property
    def e_dot(self) -> List[float]:
        """Return e_dot = v - qd [rad/s] per joint."""
        return [v - qd for v, qd in zip(self.v, self.qd)]


def _plausible_reference(point: ReferencePoint) -> None:
    """Refuse a point no arm could follow (Rejected 'reference_implausible')."""
    for what, values, bound in (('position', point.p, hardware.MAX_POSITION_RAD),
                                ('velocity', point.v, hardware.MAX_REFERENCE_VELOCITY),
                                ('acceleration', point.a, hardware.MAX_REFERENCE_ACCEL)):
        worst = max(abs(x) for x in values)
        if worst > bound:
            raise Rejected('reference_implausible', f'{what} {worst:.6g} beyond {bound:.6g}')


class ControllerSupervisor:
    """The controller's behaviour: feed it messages and ticks, publish what it returns."""

    def __init__(self, settings: Settings) -> None:
        self._settings = settings
        self.core = SlidingModeController(settings.config)
        self.rejects = RejectLog()
        self._joints = JointMap(settings.joints)
        self._ref_joints = JointMap(settings.joints, reason='reference_joint_names')
        self.reference = ReferenceTracker(settings.reference_timeout,
                                          settings.reference_horizon, settings.blend_time)
        self.feedback = FeedbackMonitor(settings.feedback_timeout)
        self._recent_refs: Deque[tuple] = deque(maxlen=RECENT_REFERENCES)
        self._last_stamp: Optional[float] = None
        self._command_stamp: Optional[float] = None  # the newest commanded sample's [s]
        self._stopped = False
        self._fresh = True  # the next accepted sample is the law's first: start from effort
        self._late_run = 0  # samples refused as late since the last one accepted
        self.counters: Dict[str, int] = {'saturated': 0, 'commands': 0, 'restarts': 0,
                                         'joints_changes': 0, 'estops': 0,
                                         'reference_clamped': 0}
        self.estopped = False  # an emergency stop is in force
        self.sample_periods: List[float] = []  # stamp differences since the last drain [s]

    # ------------------------------------------------------------------ state
    @property
    def settings(self) -> Settings:
        return self._settings

    @property
    def stopped(self) -> bool:
        return self._stopped

    @property
    def has_reference(self) -> bool:
        """True once a reference point (or the hold at the arm) is in force."""
        return self.reference.point is not None

    def drain_log(self) -> List[Tuple[str, str]]:
        """(level, text) lines to log since the last call; level: info | warn | error."""
        return self.rejects.drain()

    def _reject(self, err: Rejected, now: float) -> None:
        self.rejects.refuse(err, now)

    # ------------------------------------------------------------------ settings
    def apply(self, settings: Settings) -> None:
        """Apply new validated settings; bumpless, a new law when ``joints`` changed."""
        old, self._settings = self._settings, settings
        if settings.joints != old.joints:
            self.core = SlidingModeController(settings.config)
            self._fresh = True
            self.counters['joints_changes'] += 1
            self.rejects.note('warn', f'joints changed {old.joints} -> {settings.joints}: the '
                              'command order changed; the law restarts from the measured '
                              'torque at the next sample')
            self._joints = JointMap(settings.joints)
            self._ref_joints = JointMap(settings.joints, reason='reference_joint_names')
            self.reference.clear()
        else:
            self.core.set_config(settings.config)
        self.reference.timeout = settings.reference_timeout
        self.reference.horizon = settings.reference_horizon
        self.reference.blend_time = settings.blend_time
        self.feedback.timeout = settings.feedback_timeout

    # ------------------------------------------------------------------ inputs
    def on_reference(self, names: Sequence[str], positions: Sequence[float],
                     velocities: Sequence[float], accelerations: Sequence[float],
                     stamp: float, now: float, clock_now: float, has_point: bool = True
                     ) -> bool:
        """Take a JointTrajectory's first point; ``stamp`` 0 means ``clock_now`` [s].

        Returns True when the point was accepted.
        """
        key = (stamp, tuple(names), tuple(positions), tuple(velocities), tuple(accelerations))
        if stamp and key in self._recent_refs:
            return False  # the same point through the other subscription
        self._recent_refs.append(key)
        try:
            idx = self._ref_joints.index(names)
            if not has_point:
                raise Rejected('reference_empty', 'JointTrajectory without points')
            point = ReferencePoint.parse(idx, len(names), positions, velocities,
                                         accelerations, stamp if stamp else clock_now)
            age = clock_now - point.stamp
            if age > self._settings.reference_timeout:
                raise Rejected('reference_stale', f'stamp {point.stamp:.3f} s is {age:.3f} s '
                               f'old (reference_timeout {self._settings.reference_timeout} s)')
            if age < -hardware.MAX_CLOCK_SKEW_S:
                raise Rejected('reference_future', f'stamp {point.stamp:.3f} s is {-age:.3f} s '
                               f'ahead of the clock (at most {hardware.MAX_CLOCK_SKEW_S} s)')
            _plausible_reference(point)
        except Rejected as err:
            self._reject(err, now)
            return False
        if self.reference.offer(point, now):
            self.rejects.note('info', 'reference is back')
        return True

    def refuse_oversize(self, size: int, now: float) -> None:
        """Count a joint_states message of ``size`` bytes that is too long to decode."""
        self._reject(Rejected('oversize', f'{size} bytes serialised, more than '
                              f'{hardware.MAX_JOINT_STATE_BYTES}: not decoded'), now)

    def on_joint_state(self, names: Sequence[str], position: Sequence[float],
                       velocity: Sequence[float], effort: Sequence[float], stamp: float,
                       now: float, clock_now: Optional[float] = None,
                       wall_now: Optional[float] = None) -> Optional[Step]:
        """Run one step on a JointState at steady time ``now`` [s]; the step, or None.

        ``clock_now`` [s]: the node's clock (ROS time); a stamp more than MAX_CLOCK_SKEW_S
        ahead of it is refused, so one bad stamp cannot make every later sample look stale.
        ``wall_now`` [s]: the wall clock the stamps are taken on, read at receipt (None: no
        age check, as under use_sim_time); a sample older than ``max_sample_age`` is refused
        ('late_sample') and leaves the law untouched: the backlog a stalled host leaves is
        skipped, and the law goes on from the first fresh sample (a restart when the gap
        exceeds ``feedback_timeout``).
        """
        try:
            idx = self._joints.index(names)
            sample = JointSample.parse(idx, len(names), position, velocity, effort, stamp)
            if clock_now is not None and stamp > clock_now + hardware.MAX_CLOCK_SKEW_S:
                raise Rejected('future_stamp', f'stamp {stamp:.6f} s is {stamp - clock_now:.3f}'
                               f' s ahead of the clock (at most {hardware.MAX_CLOCK_SKEW_S} s)')
            if self._last_stamp is not None and stamp <= self._last_stamp:
                raise Rejected('stale_stamp', f'stamp {stamp:.6f} s does not follow '
                               f'{self._last_stamp:.6f} s')
            max_age = self._settings.max_sample_age
            if wall_now is not None and max_age > 0.0 and wall_now - stamp > max_age:
                raise Rejected('late_sample', f'sample {wall_now - stamp:.3f} s old at receipt '
                               f'(max_sample_age {max_age} s): not answered; a stalled '
                               'host, or clocks not synchronised between hosts')
        except Rejected as err:
            self._reject(err, now)
            if err.reason == 'late_sample':
                self._late_run += 1
            return None
        self._late_run = 0
        if self._stopped:
            return None
        if self.estopped:
            self.feedback.sample(now)  # the feedback is fine; the law is stopped
            self._last_stamp = stamp
            return None
        if sample.effort_refused:
            # The sample is used, with the law's own command in place of the bad effort.
            self._reject(Rejected('effort_implausible', 'effort NaN/Inf or beyond '
                                  f'{hardware.MAX_EFFORT_NM:g} N m: paired with the own '
                                  'command instead'), now)
        if self.feedback.sample(now):
            self.core.reset(sample.effort)
            self.rejects.note('info', 'joint_states are back: TDE restarted from '
                              f'{"the measured" if sample.effort else "the last"} torque')
        elif self._fresh and sample.effort is not None:
            # The law's first sample (start-up, or a new law after `joints` changed): the
            # buffers start from the torque the arm applies now, so the first command is
            # that torque plus Mbar u, not Mbar u alone.
            self.core.reset(sample.effort)
        self._fresh = False
        if self._last_stamp is not None and len(self.sample_periods) < MAX_PERIODS:
            self.sample_periods.append(stamp - self._last_stamp)
        self._last_stamp = stamp
        (p, v, a), timed_out = self.reference.at(stamp, sample.q, now)
        limits = self._settings.soft_limits
        (p, v, a), clamped = clamp_reference((p, v, a), limits.limits)
        if clamped:
            self.counters['reference_clamped'] += 1
        if timed_out:
            self.rejects.note('warn', f'reference silent for > {self.reference.timeout} s: '
                              'holding the last point with zero velocity and acceleration')
        pc, vc, ac = self._law_reference(stamp, (p, v, a), limits.limits)
        try:
            out = self.core.step(stamp, sample.q, sample.qd, pc, vc, ac,
                                 sample.effort if self._settings.use_effort else None,
                                 limits.effort_bounds(sample.q, sample.qd,
                                                      self.core.config.torque_limits))
        except SampleRejected as err:
            self._reject(Rejected('rejected_sample', str(err)), now)
            return None
        if not all(math.isfinite(x) for x in out.tau + out.tau_command + out.h_hat + out.s):
            self._reject(Rejected('non_finite_output', 'the law produced NaN/Inf; restarting'),
                         now)
            self.core.reset([0.0] * len(sample.q))
            return None
        self.counters['commands'] += 1
        self._command_stamp = stamp
        if out.restarted:
            self.counters['restarts'] += 1
        self.counters['saturated'] += sum(out.saturated)
        return Step(out, p, v, a, sample.q, sample.qd)

    def _law_reference(self, stamp: float, at_sample: Triple, limits) -> Triple:
        """Return the reference the law gets (the latency compensation and the preview).

        Joint i's is taken ``lead_time`` + ``reference_lead_time[i]`` [s] past the sample,
        each clamped into the soft limits; ``at_sample`` when both are 0.
        """
        cfg = self.core.config
        leads = [cfg.lead_time + r for r in cfg.reference_lead_time]
        if not any(leads):
            return at_sample
        return per_joint_point(
            lambda lead: clamp_reference(self.reference.ahead(stamp + lead, lead), limits)[0],
            leads)

    # ------------------------------------------------------------------ safety
    def tick(self, now: float) -> bool:
        """Run the feedback watchdog at steady time ``now`` [s]; True when it was lost."""
        if not self.feedback.check(now):
            return False
        self._last_stamp = None
        self.core.reset()
        self.rejects.note('error', f'{self._no_feedback()} for > {self.feedback.timeout} s: '
                          'stopped commanding (the servos hold position on their command '
                          'timeout); TDE reset')
        return True

    def _no_feedback(self) -> str:
        if self._late_run:
            return (f'joint_states late ({self._late_run} older than max_sample_age '
                    f'{self._settings.max_sample_age} s: a stalled host, or the clocks not '
                    'synchronised)')
        return 'joint_states silent'

    def set_estop(self, stopped: bool) -> None:
        """Emergency stop: no commands while ``stopped``; then restart from the measured torque.

        Engaging resets TDE; when it ends, the next sample starts the law as at start-up
        (its buffers at the torque the arm applies then), so there is no kick.
        """
        if stopped and not self.estopped:
            self.estopped = True
            self.core.reset()
            self.counters['estops'] += 1
            self.rejects.note('error', 'emergency stop: not commanding; TDE reset')
        elif not stopped and self.estopped:
            self.estopped = False
            self._fresh = True
            self.rejects.note('info', 'emergency stop over: the law restarts from the '
                              'measured torque at the next sample')

    def stop(self) -> None:
        """No further commands, whatever arrives (the node is exiting)."""
        self.feedback.force_lost()
        self._stopped = True

    # ------------------------------------------------------------------ diagnostics
    def state(self) -> Tuple[str, str]:
        """(level, message) of the loop's health: ok | warn | error."""
        if self.estopped:
            return 'warn', 'emergency stop: not commanding'
        if self.feedback.lost:
            if self._late_run:
                return 'error', f'{self._no_feedback()}: not commanding'
            return 'error', 'no joint_states: not commanding'
        if self.feedback.last is None:
            return 'warn', 'waiting for joint_states'
        if self.reference.timed_out:
            return 'warn', 'reference timed out: holding the last point'
        return 'ok', 'running'

    def counts(self) -> Dict[str, int]:
        """Every counter for the diagnostics."""
        out = {'feedback_timeouts': self.feedback.timeouts,
               'reference_timeouts': self.reference.timeouts}
        out.update(self.counters)
        if self._command_stamp is not None:  # a recorder counts commands exactly by it
            out['commands_last_stamp_ns'] = round(self._command_stamp * 1e9)
        out['rejected'] = self.rejects.total
        for reason, count in sorted(self.rejects.counts.items()):
            out[f'rejected_{reason}'] = count
        return out

    def drain_sample_periods(self) -> List[float]:
        """Stamp differences [s] of the samples since the last call."""
        out, self.sample_periods = self.sample_periods, []
        return out
