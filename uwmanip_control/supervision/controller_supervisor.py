"""Everything the controller node decides, as plain Python with the time passed in.  Pure.

``ControllerSupervisor`` owns the law (``SlidingModeController``) and guards it:

* feedback: each JointState's arrays are mapped to the ``joints`` order and checked
  (``JointSample``); stamps must increase; a sample that passes runs one law step.
* the watchdog (``tick``): joint_states silent for ``feedback_timeout`` -> stop commanding
  and reset the law; when samples come back the law restarts from the measured effort.
  The arm side's word (``servo_modes``) from before the silence is not taken: the
  side that speaks now may be another process (a driver restarted), whose samples can
  arrive before its word.  Torque acts again once ``servo_modes`` came after the silence
  began (a live arm side repeats it every ``servo_modes.REPEAT_S``).
* torque that does not act is never integrated: while the arm's side says a joint's servo
  does not apply torque (``on_servo_modes``: disabled, faulted, not enabled on the link),
  while an emergency stop is in force or not yet known (``set_estop``), and while a source
  that sends effort sends a sample without it, no command goes out and TDE stays reset.
  When torque begins to act the law starts from the measured torque and the reference is
  joined from the measured position and velocity (``ReferenceTracker.join_from``).
* the reference (``ReferenceTracker``): validated, extrapolated, held after
  ``reference_timeout``, and before the first point the arm's own position.
* settings changes: bumpless (the core's blend), a change of ``joints`` builds a new law.

Times: ``now`` is the node's steady clock [s] (watchdogs), ``stamp`` the message's stamp
[s] (the law's dt).  What the node should log comes back from ``drain_log``.
"""

from collections import deque
import math
import statistics
from typing import Deque, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core import hardware, stability
from uwmanip_control.core.joint_limits import clamp_reference, not_inside
from uwmanip_control.core.rejects import Rejected, RejectLog
from uwmanip_control.core.sliding_mode import (ControlOutput, law_leads, SampleRejected,
                                               SlidingModeController)
from uwmanip_control.core.trajectory import Point, previewed
from uwmanip_control.supervision.controller_params import Settings
from uwmanip_control.supervision.feedback import FeedbackMonitor
from uwmanip_control.supervision.joint_map import JointMap
from uwmanip_control.supervision.reference import arrived_ahead, MAX_POINTS, ReferenceTracker
from uwmanip_control.supervision.samples import ahead_of_clock, JointSample, ReferencePoint

MAX_PERIODS = 100_000  # sample periods kept between two diagnostics reads
PERIOD_SAMPLES = 9  # stamp differences whose median is the sample period the check takes
CHECK_CACHE = 8  # discrete-time checks kept (by gains, period and bounds)
GROWTH_RULES = ('eq17', 'tde_loop', 'eq17_coupled', 'tde_loop_coupled')  # value: a radius
MARGINAL = 1e-6  # a radius within this of 1 is marginal, not growing
RECENT_REFERENCES = 8  # messages remembered to drop the copy heard on the second subscription
# A reference point's arrays: (positions [rad], velocities [rad/s], accelerations [rad/s^2],
# time_from_start [s]).
PointArrays = Tuple[Sequence[float], Sequence[float], Sequence[float], float]


class Step(NamedTuple):
    """One control step: the law's output, the reference and the sample it answered.

    p, v, a: the reference at the sample; q [rad], qd [rad/s]: the sample; stamp [s]: its
    stamp.  ``e`` and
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
    stamp: float = 0.0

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
                                          settings.reference_horizon, settings.blend_time,
                                          settings.join_speed, settings.join_acceleration,
                                          settings.join_from_arm,
                                          settings.reference_stop_distance,
                                          settings.reference_stall)
        self.feedback = FeedbackMonitor(settings.feedback_timeout)
        self._recent_refs: Deque[tuple] = deque(maxlen=RECENT_REFERENCES)
        self._last_stamp: Optional[float] = None
        self._command_stamp: Optional[float] = None  # the newest commanded sample's [s]
        self._stopped = False
        # Simulated time in force (use_sim_time): the reference stream's silence is judged
        # on the node's ROS clock, the clock its points are stamped in, not the steady one
        # (a lockstep mock's simulation runs at its own pace against the wall).
        self.sim_time = False
        # Torque did not act at the last sample (or there was none): the next sample where it
        # does starts the law from the measured torque and joins the reference from the arm.
        self._torque_off = True
        self._why_off = 'no sample yet'
        self._effort_seen = False  # the source sends effort: a sample without it is suspect
        self._late_run = 0  # samples refused as late since the last one accepted
        self._pending: Optional[Tuple[JointSample, float]] = None  # refused: torque off
        self._periods: Deque[float] = deque(maxlen=PERIOD_SAMPLES)  # recent stamp steps [s]
        self._checks: Dict[tuple, list] = {}  # the discrete-time check's findings by inputs
        self._verdicts: Dict[tuple, str] = {}  # gain set -> its refusal, judged once
        self.counters: Dict[str, int] = {'saturated': 0, 'commands': 0, 'restarts': 0,
                                         'joints_changes': 0, 'estops': 0,
                                         'reference_clamped': 0, 'torque_off_samples': 0,
                                         'joins': 0}
        self.estopped = False  # an emergency stop is in force
        self.estop_known = not settings.require_arm_state  # the arm side said if one is
        self.servo_modes: Dict[str, str] = {}  # joint -> the arm side's servo mode
        self.arm_accepting = not settings.require_arm_state  # the arm side takes commands
        self._arm_why = ''  # why it does not, in its words
        self._arm_word_stale = False  # joint_states were lost since the arm side last spoke
        self.arm_limits: Optional[Dict[str, Tuple[float, float]]] = None  # the arm side's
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
            self._torque_off, self._why_off = True, 'joints changed'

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
        self.reference.configure(settings.reference_horizon, settings.reference_stop_distance)
        self.reference.stall = settings.reference_stall
        self.reference.blend_time = settings.blend_time
        self.reference.join_speed = settings.join_speed
        self.reference.join_acceleration = settings.join_acceleration
        self.reference.join_first = settings.join_from_arm
        self.feedback.timeout = settings.feedback_timeout
        if not settings.require_arm_state:
            self.estop_known = self.arm_accepting = True

    # ------------------------------------------------------------------ inputs
    def on_reference(self, names: Sequence[str], points: Sequence[PointArrays],
                     stamp: float, now: float, clock_now: float) -> bool:
        """Take a JointTrajectory's points, each for ``stamp`` + its ``time_from_start`` [s].

        ``points``: (positions [rad], velocities [rad/s], accelerations [rad/s^2],
        time_from_start [s]) in the message's order, which must be increasing time.  All or
        nothing: one bad point refuses the message, with its reason.  ``stamp`` 0 means
        ``clock_now`` [s] (as ros2_control's trajectory controller reads it); ``now`` [s]
        is the steady clock.  Returns True when the points were accepted.
        """
        key = (stamp, tuple(names), tuple((tuple(p), tuple(v), tuple(a), t)
                                          for p, v, a, t in points))
        if stamp and key in self._recent_refs:
            return False  # the same message through the other subscription
        self._recent_refs.append(key)
        try:
            idx = self._ref_joints.index(names)
            if not points:
                raise Rejected('reference_empty', 'JointTrajectory without points')
            if len(points) > MAX_POINTS:
                raise Rejected('reference_size', f'{len(points)} points in one message: at '
                               f'most {MAX_POINTS}')
            base = stamp if stamp else clock_now
            parsed: List[ReferencePoint] = []
            for positions, velocities, accelerations, time_from_start in points:
                if not (math.isfinite(time_from_start) and time_from_start >= 0.0):
                    raise Rejected('reference_time', f'time_from_start {time_from_start} s: '
                                   'a point lies at or after its message stamp')
                t_point = base + time_from_start
                if parsed and t_point <= parsed[-1].stamp:
                    raise Rejected('reference_time', f'time_from_start {time_from_start} s '
                                   'does not increase along the points')
                parsed.append(ReferencePoint.parse(idx, len(names), positions, velocities,
                                                   accelerations, t_point,
                                                   ahead=arrived_ahead(t_point, clock_now)))
            age = clock_now - parsed[0].stamp
            if age > self._settings.reference_timeout:
                raise Rejected('reference_stale', f'stamp {parsed[0].stamp:.3f} s is {age:.3f} '
                               f's old (reference_timeout {self._settings.reference_timeout} s)')
            last = parsed[-1].stamp
            if ahead_of_clock(last, clock_now):
                raise Rejected('reference_future', f'stamp {last:.3f} s is '
                               f'{last - clock_now:.3f} s ahead of the clock (at most '
                               f'{hardware.MAX_CLOCK_SKEW_S} s)')
            for point in parsed:
                _plausible_reference(point)
        except Rejected as err:
            self._reject(err, now)
            return False
        back = False
        for point in parsed:
            back = self.reference.offer(point, clock_now if self.sim_time else now) or back
        if back:
            self.rejects.note('info', 'reference is back')
        return True

    def on_servo_modes(self, modes: Mapping[str, str], accepting: bool, why: str = '',
                       limits: Optional[Mapping[str, Tuple[float, float]]] = None) -> None:
        """Take the arm side's servo modes by joint name; whether, and why not, it takes commands.

        ``why`` is the arm side's own words; ``limits`` its position limits by joint [rad].
        """
        held = [j for j in self._settings.joints if self.servo_modes.get(j) == 'TORQUE'
                and modes.get(j) not in ('TORQUE', None)]
        if held and not self._torque_off:
            # A servo left torque mode (the command watchdog's HOLD, a limit, a fault): the
            # next command starts torque mode again, from the measured torque and the arm.
            self._torque_off = True
            self._why_off = f'{", ".join(held)} left torque mode ({modes[held[0]]})'
            self.core.reset()
        self.servo_modes = dict(modes)
        self.arm_accepting = bool(accepting) or not self._settings.require_arm_state
        self._arm_word_stale = False
        self._arm_why = why
        self.arm_limits = dict(limits) if limits else None

    def _torque_refusal(self, no_effort: bool) -> str:
        """Why the torque of a command would not act now ('' when it would).

        ``no_effort``: the sample carries no effort (an implausible one is not missing).
        """
        if self.estopped:
            return 'emergency stop'
        if not self.estop_known:
            return 'the arm side has not said whether an emergency stop is latched'
        if self._settings.require_arm_state:
            if self._arm_word_stale:
                return ('the arm side has not spoken (servo_modes) since joint_states were '
                        'lost: its word from before may be a process that is gone')
            if not self.arm_accepting:
                return ('the arm side does not take commands: '
                        f'{self._arm_why or "(servo_modes)"}')
            off = [f'{j} {self.servo_modes.get(j, "unknown")}' for j in self._settings.joints
                   if self.servo_modes.get(j) not in hardware.COMMAND_ACTS_NAMES]
            if off:
                return 'servos not applying torque: ' + ', '.join(off)
        if no_effort and self._effort_seen and self._settings.use_effort:
            return 'a sample without effort from a source that sends it'
        return self.gain_refusal(self._settings) or self.limits_refusal(self._settings)

    def limits_refusal(self, settings: Settings) -> str:
        """Say why ``settings``' position limits may not run ('' when they may).

        They must lie inside the arm side's (its ``servo_modes``), once those are known.
        """
        return not_inside(settings.joints, settings.soft_limits.limits, self.arm_limits)

    @property
    def sample_period(self) -> Optional[float]:
        """Return the median of the recent stamp differences [s], None before two samples."""
        return statistics.median(self._periods) if self._periods else None

    def discrete_check(self, settings: Settings, dt: float) -> list:
        """Return the discrete-time check of ``settings`` at period dt [s] (to 0.1 ms).

        With two joints and inertia bounds it includes the coupled rule over the URDF's
        inertia matrices (about 10 ms), so it is worked out once per gain set and period
        and kept.
        """
        dt = round(dt, 4)
        key = (settings.config, dt, repr(settings.inertia_bounds), settings.check_latency)
        if key not in self._checks:
            coupled = stability.arm_inertia_matrices() \
                if settings.config.n_joints == 2 and settings.inertia_bounds else None
            if len(self._checks) >= CHECK_CACHE:
                self._checks.pop(next(iter(self._checks)))
            self._checks[key] = stability.check(settings.config, dt, settings.inertia_bounds,
                                                settings.check_latency, coupled)
        return self._checks[key]

    def gain_refusal(self, settings: Settings) -> str:
        """Why ``settings``' gains may not run ('' when they may).

        The discrete-time check finds a loop that grows (a pole radius above 1) at the
        measured sample period (the median of the first PERIOD_SAMPLES, to 1 ms), judged
        once per gain set: the jitter of a loaded host never stops a running loop; a
        runtime change is judged at the period then.  allow_unstable_gains runs it anyway.
        A marginal loop (radius 1: a law without a linear term) is the check's UNSTABLE in
        the diagnostics, not refused.
        """
        if settings.allow_unstable:
            return ''
        key = (settings.config, repr(settings.inertia_bounds), settings.check_latency)
        if key in self._verdicts:
            return self._verdicts[key]
        dt = self.sample_period
        if dt is None or dt <= 0.0 or len(self._periods) < PERIOD_SAMPLES:
            return ''  # judged once PERIOD_SAMPLES periods are known
        bad = [str(f) for f in self.discrete_check(settings, round(dt, 3))
               if f.severity is stability.Severity.UNSTABLE and f.rule in GROWTH_RULES and
               f.value > 1.0 + MARGINAL]
        why = '' if not bad else (
            f'the discrete-time check calls the gains UNSTABLE at the sample period '
            f'{dt * 1e3:.1f} ms ({bad[0]}); set allow_unstable_gains to run them')
        if len(self._verdicts) >= CHECK_CACHE:
            self._verdicts.pop(next(iter(self._verdicts)))
        self._verdicts[key] = why
        return why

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
            if clock_now is not None and ahead_of_clock(stamp, clock_now):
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
        if self.feedback.sample(now):
            self._torque_off, self._why_off = True, 'joint_states were lost'
            self.rejects.note('info', 'joint_states are back')
        self._effort_seen = self._effort_seen or sample.effort is not None
        if self._last_stamp is not None:
            self._periods.append(stamp - self._last_stamp)
        self._pending = None
        return self._run(sample, stamp, now)

    def retry(self, now: float, wall_now: Optional[float] = None) -> Optional[Step]:
        """Answer the newest sample, refused because torque did not act, once it does.

        Call when the arm side's word changes (``on_servo_modes``, ``set_estop``): the
        newest sample need not wait for the next (a lockstep mock waits for the answer).
        Not when a newer sample came, nor when it is older than ``max_sample_age`` by
        ``wall_now`` [s].
        """
        pending, self._pending = self._pending, None
        if pending is None or self._stopped:
            return None
        sample, stamp = pending
        max_age = self._settings.max_sample_age
        if stamp != self._last_stamp or (wall_now is not None and max_age > 0.0 and
                                         wall_now - stamp > max_age):
            return None
        return self._run(sample, stamp, now)

    def _run(self, sample: JointSample, stamp: float, now: float) -> Optional[Step]:
        """One law step on an accepted sample, unless the torque would not act."""
        why = self._torque_refusal(sample.effort is None and not sample.effort_refused)
        if why:
            # Torque that does not act is never integrated: no command, TDE stays reset,
            # and the reference starts from the arm when torque acts again.
            self._last_stamp = stamp
            self._pending = (sample, stamp)
            self.counters['torque_off_samples'] += 1
            if not self._torque_off or why != self._why_off:
                self.core.reset()
                self.rejects.note('warn', f'not commanding: {why}; TDE reset')
            self._torque_off, self._why_off = True, why
            return None
        if sample.effort_refused:
            # The sample is used, with the law's own command in place of the bad effort.
            self._reject(Rejected('effort_implausible', 'effort NaN/Inf or beyond '
                                  f'{hardware.MAX_EFFORT_NM:g} N m: paired with the own '
                                  'command instead'), now)
        if self._torque_off:
            # Torque acts from this sample (start-up, enable, a hold, a fault or a stop
            # ended): the buffers start from the torque the arm applies now, so the first
            # command is that torque plus Mbar u, and the reference joins from the arm.
            self._torque_off = False
            self.core.reset(sample.effort)
            joined = ''
            if self._settings.join_from_arm:
                self.reference.join_from(sample.q, sample.qd, stamp)
                self.counters['joins'] += 1
                joined = ' and joins the reference from the arm'
            self.rejects.note('info', f'torque acts ({self._why_off} before): the law starts '
                              f'from {"the measured" if sample.effort else "the last"} '
                              f'torque{joined}')
        if self._last_stamp is not None and self._last_stamp < stamp and \
                len(self.sample_periods) < MAX_PERIODS:
            self.sample_periods.append(stamp - self._last_stamp)
        self._last_stamp = stamp
        stops = self.reference.stops
        # (under simulated time, the sample's stamp is the ROS clock's reading of it)
        (p, v, a), timed_out = self.reference.at(stamp, sample.q,
                                                 stamp if self.sim_time else now)
        if self.reference.stops > stops:
            self.rejects.note('warn', f'reference silent for > {self.reference.stall} s: '
                              'slowing along the points received to rest at the last')
        limits = self._settings.soft_limits
        (p, v, a), clamped = clamp_reference((p, v, a), limits.limits)
        if clamped:
            self.counters['reference_clamped'] += 1
        if timed_out:
            self.rejects.note('warn', f'reference silent for > {self.reference.timeout} s: '
                              'the reference rests at the last point')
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
        return Step(out, p, v, a, sample.q, sample.qd, stamp)

    def _law_reference(self, stamp: float, at_sample: Point, limits) -> Point:
        """Return the reference the law gets (the latency compensation and the preview).

        Joint i's is taken ``lead_time`` + ``reference_lead_time[i]`` [s] past the sample,
        each clamped into the soft limits; ``at_sample`` when both are 0.
        """
        leads = law_leads(self.core.config)
        if not any(leads):
            return at_sample
        return previewed(lambda t: clamp_reference(self.reference.ahead(t), limits)[0], stamp,
                         leads)

    # ------------------------------------------------------------------ safety
    def tick(self, now: float) -> bool:
        """Run the feedback watchdog at steady time ``now`` [s]; True when it was lost."""
        if not self.feedback.check(now):
            return False
        self._last_stamp = None
        self.core.reset()
        self._torque_off, self._why_off = True, 'joint_states were lost'
        self._arm_word_stale = self._settings.require_arm_state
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

    def set_estop(self, stopped: bool, known: bool = True) -> None:
        """Emergency stop: no commands while ``stopped``; then restart from the measured torque.

        ``known``: the arm side has said whether a stop is latched (until then, nothing is
        commanded).  Engaging resets TDE; when it ends, the next sample where torque acts
        starts the law from the torque the arm applies then and joins the reference from the
        arm, so there is no kick.
        """
        self.estop_known = self.estop_known or known
        if stopped and not self.estopped:
            self.estopped = True
            self.core.reset()
            self.counters['estops'] += 1
            self.rejects.note('error', 'emergency stop: not commanding; TDE reset')
        elif not stopped and self.estopped:
            self.estopped = False
            self.rejects.note('info', 'emergency stop over: the law restarts from the '
                              'measured torque at the next sample where torque acts')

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
        if self._torque_off and self._why_off:
            return 'warn', f'not commanding: {self._why_off}'
        if self.reference.timed_out:
            return 'warn', 'reference timed out: holding the last point'
        return 'ok', 'running'

    def counts(self) -> Dict[str, int]:
        """Every counter for the diagnostics."""
        out = {'feedback_timeouts': self.feedback.timeouts,
               'reference_timeouts': self.reference.timeouts,
               'reference_stops': self.reference.stops}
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
