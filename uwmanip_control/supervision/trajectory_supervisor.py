"""What the trajectory node decides: the profile's time, its changes, pause, restart, limits.

Pure: every call takes the time it happens at, ``now`` [s] on the node's ROS clock (the
clock of the points' stamps) and, where a wait is timed, ``wall_now`` [s] on a monotonic
clock.  Nothing here reads a clock, sleeps or knows of rclpy; ``trajectory_node`` wires it to
topics and timers and says what it logs.

The node works at its frontier: the point published at ``now`` is for ``now + lookahead``.
Profile time t is that point's, valid at clock time t0 + t (t0 = ``start_time``, or the
first frontier, so the first point is the profile's t = 0); a profile change, a restart or a
pause takes effect there, after the points already sent.  A ``start_time`` that lies before
the first frontier is not skipped: the first tick also gives the profile's points from
t0 (or from ``now``, when t0 has passed) up to the frontier, one per period (``lead_in``).
"""

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from uwmanip_control.core import kinematics, waypoints
from uwmanip_control.core.arm_description import ARM_JOINTS
from uwmanip_control.core.jog import JogProfile, SINGULAR_SIN
from uwmanip_control.core.joint_limits import not_inside
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.trajectory import (HoldProfile, Point, ProfileKind,
                                             ReferenceGenerator, rest_to_rest_duration,
                                             setpoint_from, StartFrom)
from uwmanip_control.supervision.joint_map import JointMap
from uwmanip_control.supervision.samples import ReferencePoint
from uwmanip_control.supervision.trajectory_params import Settings

PLANE_TOLERANCE_M = 0.005  # [m] a tool goal's y off the arm's plane that is still its plane
MAX_START_AHEAD_S = 60.0  # [s] a trajectory stamped further ahead of the frontier is refused
Log = Tuple[str, str]  # (level: 'info', 'warn' or 'error', message)


class TrajectorySupervisor:
    """The reference the trajectory node publishes, as a function of the calls it gets."""

    def __init__(self, settings: Settings, wall_now: float, source: str) -> None:
        """Start with ``settings``; ``source`` names the held reference's topic (for logs)."""
        self.settings = settings
        self.source = source
        self._t0: Optional[float] = None if settings.start_time < 0.0 else settings.start_time
        self.generator: Optional[ReferenceGenerator] = None
        self.arm_limits: Optional[Dict[str, Tuple[float, float]]] = None  # servo_modes'
        self.limits_refusal = ''  # why position_limits may not run against the arm side's
        self.restarts = 0
        self.paused = False  # an emergency stop holds the reference
        self._pause_t: Optional[float] = None  # profile time [s] at the pause
        self.started_from: Optional[StartFrom] = None  # set when the first point goes out
        self._start_point: Optional[Point] = None
        self.waiting = settings.start_from is StartFrom.REFERENCE
        self._wait_until = wall_now + settings.start_wait
        self._joints = JointMap(settings.joints, 'reference_joint_names')
        self._arm_joints = JointMap(ARM_JOINTS)  # the URDF's chain, shoulder then elbow
        self.published = 0
        self._lead_in: List[Tuple[float, Point]] = []  # (clock time [s], point) before the first
        self._log: List[Log] = []
        # The goal followed: (target [rad] in joints order, clock time [s] its reference
        # arrives, clock times [s] of a trajectory's points), and whether the arm has come
        # within goal_tolerance of it.
        self._goal: Optional[Tuple[Tuple[float, ...], float, Tuple[float, ...]]] = None
        self._goal_arrived = False
        self._aborted = ''  # why the goal followed was given up ('' if it was not)
        # Waypoint trajectories: one accepted for a later start, and one built to become
        # the profile when ``apply`` makes the profile 'trajectory'.
        self._scheduled: Optional[Tuple[float, List[str], List[waypoints.Waypoint]]] = None
        # What the next ``apply`` of profile 'trajectory' or 'jog' starts.
        self._staged: Optional[Any] = None

    def drain_log(self) -> List[Log]:
        """Return what happened since the last call, for the node to log."""
        out, self._log = self._log, []
        return out

    # ------------------------------------------------------------------ time
    def frontier(self, now: float) -> float:
        """Return the clock time [s] of the point published at ``now``: + ``lookahead``."""
        return now + self.settings.lookahead

    def profile_time(self, now: float) -> float:
        """Return the profile time t [s] of the point published at ``now``."""
        frontier = self.frontier(now)
        if self._t0 is None:
            self._t0 = frontier
        return frontier - self._t0

    def _profile(self, s: Settings, t: float, current: Optional[Sequence[float]],
                 keep: bool = False):
        """Return the profile ``s`` names, from ``current`` at profile time t [s].

        'trajectory' and 'jog': the profile staged for it, or with ``keep`` the one running
        (a change of another parameter), else a hold (a jog at rest) where the reference
        is.
        """
        if s.kind is ProfileKind.SINE:
            return s.sine
        start = current if current is not None else s.sine.sample(t)[0]
        if s.kind is ProfileKind.SETPOINT:
            return setpoint_from(start, list(s.setpoint.target), s.setpoint.duration, t)
        kinds = {ProfileKind.TRAJECTORY: waypoints.WaypointSpline, ProfileKind.JOG: JogProfile}
        if s.kind in kinds:
            staged, self._staged = self._staged, None
            if isinstance(staged, kinds[s.kind]):
                return staged
            running = self.generator.profile if self.generator is not None else None
            if keep and isinstance(running, kinds[s.kind]):
                return running
            if s.kind is ProfileKind.JOG:  # at rest until a jog comes
                n = len(start)
                return JogProfile(t, (list(start), [0.0] * n, [0.0] * n), s.position_limits,
                                  s.jog_speed, s.acceleration_limits)
        return HoldProfile(tuple(start))

    def _join(self, t: float, point: Point) -> None:
        """Start the configured profile at time t [s] from ``point`` (p, v, a), blended."""
        self.generator = ReferenceGenerator(self._profile(self.settings, t, point[0]),
                                            self.settings.blend_time)
        self.generator.begin_from(t, point)

    # ------------------------------------------------------------------ inputs
    def on_held_reference(self, names: Sequence[str], positions: Sequence[float],
                          velocities: Sequence[float], accelerations: Sequence[float]) -> bool:
        """Take the controller's held reference while waiting for it; True when taken.

        Parsed as the controller parses a reference (``ReferencePoint.parse``); one that
        does not name our joints, or is malformed, leaves the node waiting.
        """
        if not self.waiting:
            return False
        try:
            idx = self._joints.index(names)
            point = ReferencePoint.parse(idx, len(names), positions, velocities,
                                         accelerations, 0.0)
        except Rejected:
            return False
        self._start_point = (point.p, point.v, point.a)
        self.waiting = False
        self._log.append(('info', f'starting from the held reference {point.p} rad'))
        return True

    def check(self, values: Mapping[str, Any]) -> Settings:
        """Validate a change: the specs' rules, and position_limits inside the arm side's."""
        new = Settings(dict(values))
        why = not_inside(new.joints, new.position_limits, self.arm_limits)
        if why:
            raise ValueError(why)
        return new

    def on_arm_limits(self, limits: Optional[Dict[str, Tuple[float, float]]]) -> None:
        """Take the arm side's limits (servo_modes): a reference outside them is not sent."""
        self.arm_limits = limits
        self._judge_limits()

    def _judge_limits(self) -> None:
        why = not_inside(self.settings.joints, self.settings.position_limits, self.arm_limits)
        if why and not self.limits_refusal:
            self._log.append(('error', f'not publishing: {why}'))
        elif self.limits_refusal and not why:
            self._log.append(('info', "position_limits inside the arm side's: publishing"))
        self.limits_refusal = why

    def apply(self, new: Settings, now: float) -> None:
        """Make validated settings current at ``now``: the profile blends into the new one.

        A goal followed is superseded (``goal_started`` follows the next one).
        """
        old = self.settings
        self.settings = new
        self._judge_limits()
        if new.joints != old.joints:
            self._joints = JointMap(new.joints, 'reference_joint_names')
        if self.generator is None or new.joints != old.joints or self.paused:
            self._supersede()
            if self.generator is not None and new.joints != old.joints:
                self.generator = None
            return  # paused: the reference holds; the new profile starts when the stop ends
        t = self.profile_time(now)
        current = self.generator.sample(t)[0]
        running = self.generator.profile
        profile = self._profile(new, t, current, keep=True)
        self.generator.blend_time = new.blend_time
        if profile is running:
            return  # another parameter changed: the trajectory runs on
        self._supersede()
        self.generator.switch(t, profile)
        self._log.append(('info', f'profile {new.kind.value} from t = {t:.3f} s'))

    def _supersede(self) -> None:
        """End the goal followed and a trajectory scheduled: the profile changed."""
        if self._goal is not None or self._scheduled is not None:
            self._log.append(('info', 'the goal is superseded by a change of the profile'))
        self._goal = None
        self._scheduled = None

    def restart(self, now: float) -> Tuple[bool, str]:
        """Begin the configured profile at t = 0 at ``now``, joining the current reference.

        The reference keeps its position, velocity and acceleration at this instant and
        blends into the profile over ``blend_time``.  Refused while paused or waiting.
        """
        if self.paused:
            return False, 'paused by the emergency stop'
        if self.waiting:
            return False, f'waiting for {self.source}'
        message = f'profile {self.settings.kind.value} restarted at t = 0'
        if self.generator is None:
            return True, message  # not started yet: the first point is t = 0 anyway
        current = self.generator.sample(self.profile_time(now))
        self._t0 = self.frontier(now)
        self._supersede()
        self._join(0.0, current)
        self.restarts += 1
        self._log.append(('info', message))
        return True, message

    def on_estop(self, stopped: bool, now: float) -> None:
        """Pause: the reference comes to rest where it is; resume: the profile goes on.

        Profile time stands still while paused, and the profile resumes from the held point
        with a blend over ``blend_time``.
        """
        if stopped and not self.paused:
            self.paused = True
            if self._scheduled is not None or isinstance(
                    getattr(self.generator, 'profile', None), waypoints.WaypointSpline):
                self._abort('the emergency stop ended the trajectory: it holds where it '
                            'stopped')
            if self.generator is not None:
                t = self.profile_time(now)
                self._pause_t = t
                self.generator.switch(t, HoldProfile(tuple(self.generator.sample(t)[0])))
            self._log.append(('warn', 'emergency stop: the reference holds'))
        elif not stopped and self.paused:
            self.paused = False
            if self.generator is not None and self._pause_t is not None:
                t_now = self.profile_time(now)
                current = self.generator.sample(t_now)
                self._t0 += t_now - self._pause_t  # the paused time does not count
                self._join(self._pause_t, current)
            self._pause_t = None
            self._log.append(('info', 'emergency stop over: the profile resumes'))

    # ------------------------------------------------------------------ goals
    def goal(self, names: Sequence[str], positions: Sequence[float], now: float
             ) -> Dict[str, Any]:
        """Return the parameter values that make a joint goal the running profile.

        ``names`` / ``positions`` [rad]: a subset of ``joints`` by name (the others keep
        where the reference is).  The move is the setpoint profile, rest to rest from the
        reference at ``now``'s frontier, as short as ``speed_limits`` and
        ``acceleration_limits`` allow.  Raises Rejected (the reason says why): unknown or
        repeated joints, lengths that differ, a value not finite or outside
        ``position_limits``, no reference yet, an emergency stop.
        """
        s = self.settings
        if len(names) != len(positions) or not names:
            raise Rejected('goal_malformed', f'{len(names)} names and {len(positions)} '
                           'positions: one position per named joint')
        if len(set(names)) != len(names):
            raise Rejected('goal_malformed', f'a joint named twice: {list(names)}')
        unknown = [n for n in names if n not in s.joints]
        if unknown:
            raise Rejected('goal_unknown_joint', f'{unknown} not among joints {s.joints}')
        if self.paused:
            raise Rejected('goal_paused', 'an emergency stop holds the reference')
        if self.generator is None or self.waiting:
            raise Rejected('goal_not_started', 'no reference published yet')
        current = list(self.generator.sample(self.profile_time(now))[0])
        target = list(current)
        for name, x in zip(names, positions):
            j = s.joints.index(name)
            lo, hi = s.position_limits[j]
            if not math.isfinite(x):
                raise Rejected('goal_not_finite', f'{name} at {x}')
            if not lo <= x <= hi:
                raise Rejected('goal_beyond_limits', f'{name} at {x:.4g} rad is outside '
                               f'position_limits [{lo:g}, {hi:g}]')
            target[j] = float(x)
        duration = rest_to_rest_duration(current, target, s.speed_limits, s.acceleration_limits)
        return {'profile': ProfileKind.SETPOINT.value, 'target': target,
                'move_duration': duration}

    def tool_goal(self, frame: str, x: float, y: float, z: float, now: float
                  ) -> Dict[str, Any]:
        """Return the parameter values of the joint goal that puts the tool at (x, z) [m].

        In the arm's base frame (``frame`` empty or the URDF's root; no transform is
        looked up), in its plane (``y`` within ``PLANE_TOLERANCE_M``); the inverse of
        ``core.kinematics`` with ``elbow`` (nearest: the solution nearer the reference),
        inside ``position_limits``.  Raises Rejected saying why.
        """
        base = kinematics.base_frame()
        if frame not in ('', base):
            raise Rejected('tool_goal_frame', f'frame {frame!r}: give the point in {base} '
                           '(no transform is looked up)')
        if not all(math.isfinite(c) for c in (x, y, z)):
            raise Rejected('goal_not_finite', f'tool point ({x}, {y}, {z}) m')
        if abs(y) > PLANE_TOLERANCE_M:
            raise Rejected('tool_goal_off_plane', f'y = {y:.4g} m: the arm moves in its x-z '
                           f'plane (|y| <= {PLANE_TOLERANCE_M} m)')
        s = self.settings
        try:  # where the URDF's shoulder and elbow are in our joints
            idx = self._arm_joints.index(s.joints)
        except Rejected:
            raise Rejected('tool_goal_joints', f"joints {s.joints} lack the URDF's "
                           f'{list(ARM_JOINTS)}') from None
        near = None
        if self.generator is not None:
            ref = self.generator.sample(self.profile_time(now))[0]
            near = [ref[i] for i in idx]
        limits = [s.position_limits[i] for i in idx]
        try:
            q = kinematics.inverse(x, z, s.elbow, near=near or [0.0, 0.0], limits=limits)
        except kinematics.Unreachable as err:
            raise Rejected('tool_goal_unreachable', str(err)) from None
        return self.goal([s.joints[i] for i in idx], list(q), now)

    def goal_started(self, values: Mapping[str, Any], now: float) -> None:
        """Follow the goal whose ``values`` (``goal``'s) were applied at ``now``.

        Its reference arrives ``lookahead`` + the move (or the blend into it, if longer)
        later.
        """
        s = self.settings
        self._goal = (tuple(values['target']), now + s.lookahead +
                      max(float(values['move_duration']), s.blend_time), ())
        self._goal_arrived = False
        self._aborted = ''

    def _abort(self, why: str) -> None:
        self._aborted = why
        self._goal = None
        self._scheduled = None
        self._log.append(('warn', why))

    # ------------------------------------------------------------------ trajectories
    def trajectory(self, names: Sequence[str], points: Sequence[waypoints.Waypoint],
                   stamp: float, now: float) -> Optional[waypoints.WaypointSpline]:
        """Take a waypoint trajectory received at ``now`` [s]; return the spline to start.

        None when it is scheduled for its stamp (``due_trajectory`` hands it over then).

        ``names``: the joints the points' values are for, a subset of ``joints`` (the
        others keep where the reference is at the start); ``points``: times [s] from the
        start and values in ``names`` order; ``stamp`` [s]: the start on the node's clock
        (0: now).  It starts at the stamp or, if earlier, at the frontier (the points
        already sent stay as sent), and is joined from the reference there.  A first point
        at time 0 stands for the reference itself (a planner's current state) and is
        dropped when within ``goal_tolerance`` of it.  Raises Rejected saying why, and
        nothing changes.
        """
        s = self.settings
        if not names or len(set(names)) != len(names):
            raise Rejected('trajectory_malformed', f'joint_names {list(names)}: distinct '
                           'names, at least one')
        unknown = [n for n in names if n not in s.joints]
        if unknown:
            raise Rejected('trajectory_unknown_joint', f'{unknown} not among joints '
                           f'{s.joints}')
        if self.paused:
            raise Rejected('trajectory_paused', 'an emergency stop holds the reference')
        if self.generator is None or self.waiting:
            raise Rejected('trajectory_not_started', 'no reference published yet')
        frontier = self.frontier(now)
        start = frontier if stamp <= frontier else stamp
        if start - frontier > MAX_START_AHEAD_S:
            raise Rejected('trajectory_too_late', f'stamped {start - frontier:.1f} s after '
                           f'the frontier; at most {MAX_START_AHEAD_S:g} s')
        spline = self._spline_at(start, names, points, now)  # judged now, in full
        if start > frontier:
            self._scheduled = (start, list(names), list(points))
            self._log.append(('info', f'trajectory of {len(points)} points scheduled in '
                                      f'{start - frontier:.3f} s'))
            return None
        return spline

    def due_trajectory(self, now: float) -> Optional[waypoints.WaypointSpline]:
        """Return the scheduled trajectory once its start reaches the frontier at ``now``.

        Built from the reference there.  None: none is due; Rejected: it no longer fits
        (the profile changed meanwhile), and it is dropped.
        """
        if self._scheduled is None or self._scheduled[0] > self.frontier(now):
            return None
        _, names, points = self._scheduled
        self._scheduled = None
        return self._spline_at(self.frontier(now), names, points, now)

    def _spline_at(self, start: float, names: Sequence[str],
                   points: Sequence[waypoints.Waypoint], now: float
                   ) -> waypoints.WaypointSpline:
        """Return the spline from the reference at clock time ``start`` [s] through ``points``.

        Inside position_limits, speed_limits and acceleration_limits, or Rejected.
        """
        s = self.settings
        t_start = self.profile_time(now) + start - self.frontier(now)
        join = self.generator.sample(t_start)
        where = [s.joints.index(n) for n in names]
        full = []
        for k, wp in enumerate(points):
            values = []
            for field, fill in (('positions', join[0]), ('velocities', None),
                                ('accelerations', None)):
                given = getattr(wp, field)
                if given is None:
                    values.append(None)
                    continue
                if len(given) != len(names):
                    raise Rejected('trajectory_malformed', f'point {k}: {len(given)} {field} '
                                   f'for {len(names)} joint_names')
                row = list(fill) if fill is not None else [0.0] * len(s.joints)
                for j, x in zip(where, given):
                    row[j] = float(x)
                values.append(tuple(row))
            full.append(waypoints.Waypoint(float(wp.time), *values))
        if full and full[0].time == 0.0:  # a planner's "where you are now"
            off = [abs(a - b) for a, b in zip(full[0].positions, join[0])]
            if any(e > tol for e, tol in zip(off, s.goal_tolerance)) or \
                    not all(math.isfinite(e) for e in off):
                raise Rejected('trajectory_times', f'the point at time 0 is {_fmt(off)} rad '
                               f'from the reference (goal_tolerance {list(s.goal_tolerance)}): '
                               'give it a time to get there')
            full = full[1:]
        for k, wp in enumerate(full):
            for j, (x, (lo, hi)) in enumerate(zip(wp.positions, s.position_limits)):
                if math.isfinite(x) and not lo <= x <= hi:
                    raise Rejected('trajectory_beyond_limits', f'point {k}: {s.joints[j]} at '
                                   f'{x:.4g} rad is outside position_limits [{lo:g}, {hi:g}]')
        spline = waypoints.plan(join, t_start, full)
        why = waypoints.beyond_limits(spline, s.position_limits, s.speed_limits,
                                      s.acceleration_limits, s.joints)
        if why:
            raise Rejected('trajectory_beyond_limits', why)
        return spline

    def start_trajectory(self, spline: waypoints.WaypointSpline, now: float
                         ) -> Dict[str, Any]:
        """Begin following ``spline`` at ``now``; the parameter values still to apply.

        When the profile is another, ``{'profile': 'trajectory'}``: the spline is staged
        and the ``apply`` of those values starts it (validated and recorded as every
        change is).  When it is 'trajectory' already, it replaces the one running at once
        and nothing is to apply.  It starts from the reference, so nothing is blended.
        Then ``trajectory_started``.
        """
        if self.settings.kind is not ProfileKind.TRAJECTORY:
            self._staged = spline
            return {'profile': ProfileKind.TRAJECTORY.value}
        self.generator.switch(self.profile_time(now), spline)
        return {}

    # ------------------------------------------------------------------ jogging
    def jog(self, names: Sequence[str], velocities: Sequence[float], now: float
            ) -> Dict[str, Any]:
        """Jog joints at ``velocities`` [rad/s] by name; return the values still to apply.

        The others come to rest; from ``now``'s frontier for ``jog_timeout``.  The values:
        ``{'profile': 'jog'}`` when jogging begins, else none.  Raises Rejected.
        """
        s = self.settings
        if not names or len(names) != len(velocities) or len(set(names)) != len(names):
            raise Rejected('jog_malformed', f'{len(names)} names and {len(velocities)} '
                           'velocities: one velocity per named joint, each joint once')
        unknown = [n for n in names if n not in s.joints]
        if unknown:
            raise Rejected('jog_unknown_joint', f'{unknown} not among joints {s.joints}')
        if not all(math.isfinite(v) for v in velocities):
            raise Rejected('jog_not_finite', f'velocities {list(velocities)}')
        full = [0.0] * len(s.joints)
        for name, v in zip(names, velocities):
            full[s.joints.index(name)] = float(v)
        return self._jog(lambda jog, t: jog.command_joints(full, t, s.jog_timeout), now)

    def jog_tool(self, vx: float, vz: float, now: float) -> Dict[str, Any]:
        """Jog the tool point at (vx, vz) [m/s] in ``arm_base_link``'s x-z plane, as ``jog``.

        Its length is clamped to ``jog_tool_speed``.  Raises Rejected.
        """
        s = self.settings
        if not (math.isfinite(vx) and math.isfinite(vz)):
            raise Rejected('jog_not_finite', f'tool velocity ({vx}, {vz}) m/s')
        try:
            idx = self._arm_joints.index(s.joints)
        except Rejected:
            raise Rejected('jog_joints', f"joints {s.joints} lack the URDF's "
                           f'{list(ARM_JOINTS)}') from None
        if self.generator is not None and not self.paused and not self.waiting:
            q2 = self.generator.sample(self.profile_time(now))[0][idx[1]]
            if abs(math.sin(q2)) < SINGULAR_SIN / 2.0:
                raise Rejected('jog_singular', f'the arm is stretched or folded (q2 = '
                               f'{q2:.4g} rad): no joint velocity moves the tool every way; '
                               'jog the elbow (~/jog) first')
        speed = math.hypot(vx, vz)
        if speed > s.jog_tool_speed:
            vx, vz = vx * s.jog_tool_speed / speed, vz * s.jog_tool_speed / speed
        return self._jog(lambda jog, t: jog.command_tool(vx, vz, idx, t, s.jog_timeout), now)

    def _jog(self, command, now: float) -> Dict[str, Any]:
        s = self.settings
        if self.paused:
            raise Rejected('jog_paused', 'an emergency stop holds the reference')
        if self.generator is None or self.waiting:
            raise Rejected('jog_not_started', 'no reference published yet')
        t = self.profile_time(now)
        running = self.generator.profile
        if s.kind is ProfileKind.JOG and isinstance(running, JogProfile):
            command(running, t)
            return {}
        jog = JogProfile(t, self.generator.sample(t), s.position_limits, s.jog_speed,
                         s.acceleration_limits)
        command(jog, t)
        self._staged = jog
        return {'profile': ProfileKind.JOG.value}

    def unstage(self) -> None:
        """Forget the profile staged (what ``start_trajectory`` or ``jog`` returned failed)."""
        self._staged = None

    def trajectory_started(self, spline: waypoints.WaypointSpline) -> None:
        """Follow ``spline``'s progress and arrival in ``goal_state``."""
        to_clock = self._t0
        self._goal = (tuple(spline.last), spline.end + to_clock,
                      tuple(t + to_clock for t in spline.waypoint_times))
        self._goal_arrived = False
        self._aborted = ''
        self._log.append(('info', f'trajectory of {len(spline.waypoint_times)} points '
                                  f'({spline.interpolation.value}), '
                                  f'{spline.end - spline.start:.3f} s'))

    def goal_state(self, now: float, q: Optional[Sequence[float]]) -> Tuple[str, str, str]:
        """Return (state, text, progress) of the goal or trajectory followed.

        States: scheduled (a trajectory waits for its stamp); moving; settling (the
        reference has arrived, the arm is not yet within ``goal_tolerance``); arrived;
        aborted (an emergency stop ended it); '' when nothing is followed.  Progress: a
        trajectory's points passed, 'k/n' ('' for a goal).
        ``q``: the arm's latest positions [rad] in ``joints`` order (None: not known).
        """
        if self._goal is None and self._scheduled is not None:
            start, _, points = self._scheduled
            return 'scheduled', (f'a trajectory of {len(points)} points starts in '
                                 f'{max(start - now, 0.0):.2f} s'), ''
        if self._goal is None:
            return ('aborted', self._aborted, '') if self._aborted else ('', '', '')
        target, arrive, passes = self._goal
        progress = f'{sum(t <= now for t in passes)}/{len(passes)}' if passes else ''
        if now < arrive:
            return 'moving', (f'moving to {_fmt(target)} rad, {arrive - now:.2f} s to go'
                              + (f', {progress} points passed' if passes else '')), progress
        if q is None:
            return ('settling', f'the reference is at {_fmt(target)} rad; no joint_states',
                    progress)
        err = [abs(a - b) for a, b in zip(q, target)]
        if all(e <= tol for e, tol in zip(err, self.settings.goal_tolerance)):
            self._goal_arrived = True
        if self._goal_arrived:
            return ('arrived', f'arrived at {_fmt(target)} rad (error {_fmt(err)} rad)',
                    progress)
        return 'settling', (f'the reference is at {_fmt(target)} rad; the arm {_fmt(err)} rad '
                            'off'), progress

    def tool(self, names: Sequence[str], positions: Sequence[float]
             ) -> Optional[kinematics.Tool]:
        """Return the tool's point and pitch at a JointState's positions, or None.

        The URDF's joints are found by name; None when they are missing, repeated or not
        finite (a gripper's own message, say).
        """
        try:
            idx = self._arm_joints.index(names)
        except Rejected:
            return None
        if len(positions) != len(names):
            return None
        q = [float(positions[i]) for i in idx]
        if not all(math.isfinite(x) for x in q):
            return None
        return kinematics.forward(q)

    # ------------------------------------------------------------------ output
    def tick(self, now: float, wall_now: float) -> Optional[Point]:
        """Return the point (p, v, a) to publish at ``now``, for ``now + lookahead``; or None.

        None while waiting for the held reference (until ``start_wait`` has passed on the
        monotonic clock) and while ``position_limits`` are not inside the arm side's.
        """
        if self.waiting:
            if wall_now < self._wait_until:
                return None
            self.waiting = False
            self._log.append(('warn', f'no {self.source} within start_wait '
                                      f'({self.settings.start_wait:g} s): starting from '
                                      'the profile'))
        if self.limits_refusal:
            return None
        t = self.profile_time(now)
        if self.generator is None:
            self.generator = ReferenceGenerator(self._profile(self.settings, t, None),
                                                self.settings.blend_time)
            self.started_from = StartFrom.PROFILE
            if self._start_point is not None:
                self.generator.begin_from(t, self._start_point)
                self._start_point = None
                self.started_from = StartFrom.REFERENCE
            else:
                self._lead_in = self._points_before(now, t)
                self.published += len(self._lead_in)
        self.published += 1
        if isinstance(self.generator.profile, JogProfile):
            self.generator.profile.advance(t)  # the jog's state, as published
        return self.generator.sample(t)

    def lead_in(self) -> List[Tuple[float, Point]]:
        """Return, once, the points the first tick gave before its frontier point.

        Each is (clock time [s], point): the profile from ``start_time`` (or from the first
        tick's ``now``, if later) at ``rate_hz``, up to the frontier, so a profile that
        starts within the lookahead is followed from its start.  Empty when ``start_time``
        is not set (t = 0 is the first frontier) or the profile starts from the reference.
        """
        out, self._lead_in = self._lead_in, []
        return out

    def _points_before(self, now: float, t: float) -> List[Tuple[float, Point]]:
        """Return the profile's points from max(t0, ``now``) to before profile time t."""
        if self.settings.start_time < 0.0 or isinstance(self.generator.profile, JogProfile):
            return []
        period = 1.0 / self.settings.rate_hz
        first = max(0.0, now - self._t0)
        count = max(0, math.ceil((t - first) / period - 0.5))
        taus = [first + k * period for k in range(count)]
        return [(self._t0 + tau, self.generator.sample(tau)) for tau in taus]

    def status(self) -> Tuple[str, str, Dict[str, Any]]:
        """Return (level, message, values) for the node's diagnostics."""
        message = f'waiting for {self.source}' if self.waiting \
            else f'profile {self.settings.kind.value}'
        if self.paused:
            message = 'paused: emergency stop'
        level = 'ok'
        if self.limits_refusal:
            level, message = 'error', f'not publishing: {self.limits_refusal}'
        started = self.started_from.value if self.started_from is not None else ''
        return level, message, {'profile': self.settings.kind.value,
                                'published': self.published, 'started_from': started,
                                'emergency_stop': self.paused,
                                'arm_limits_known': self.arm_limits is not None}


def _fmt(values: Sequence[float]) -> str:
    return '[' + ', '.join(f'{x:.4f}' for x in values) + ']'
