"""What the trajectory node decides: the profile's time, its changes, pause, restart, limits.

Pure: every call takes the time it happens at, ``now`` [s] on the node's ROS clock (the
clock of the points' stamps) and, where a wait is timed, ``wall_now`` [s] on a monotonic
clock.  Nothing here reads a clock, sleeps or knows of rclpy; ``trajectory_node`` wires it to
topics and timers and says what it logs.

The node works at its frontier: the point published at ``now`` is for ``now + lookahead``.
Profile time t is that point's, valid at clock time t0 + t (t0 = ``start_time``, or the
first frontier, so the first point is the profile's t = 0); a profile change, a restart or a
pause takes effect there, after the points already sent.
"""

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from uwmanip_control.core import kinematics
from uwmanip_control.core.arm_description import ARM_JOINTS
from uwmanip_control.core.joint_limits import not_inside
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.trajectory import (HoldProfile, Point, ProfileKind,
                                             ReferenceGenerator, rest_to_rest_duration,
                                             setpoint_from, StartFrom)
from uwmanip_control.supervision.joint_map import JointMap
from uwmanip_control.supervision.samples import ReferencePoint
from uwmanip_control.supervision.trajectory_params import Settings

PLANE_TOLERANCE_M = 0.005  # [m] a tool goal's y off the arm's plane that is still its plane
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
        self._log: List[Log] = []
        # The goal followed: (target [rad] in joints order, monotonic time [s] its reference
        # arrives), and whether the arm has come within goal_tolerance of it.
        self._goal: Optional[Tuple[Tuple[float, ...], float]] = None
        self._goal_arrived = False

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

    def _profile(self, s: Settings, t: float, current: Optional[Sequence[float]]):
        if s.kind is ProfileKind.SINE:
            return s.sine
        start = current if current is not None else s.sine.sample(t)[0]
        if s.kind is ProfileKind.SETPOINT:
            return setpoint_from(start, list(s.setpoint.target), s.setpoint.duration, t)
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
        if self._goal is not None:
            self._log.append(('info', 'the goal is superseded by a change of the profile'))
            self._goal = None
        self._judge_limits()
        if new.joints != old.joints:
            self._joints = JointMap(new.joints, 'reference_joint_names')
        if self.generator is None or new.joints != old.joints:
            self.generator = None
            return
        if self.paused:
            return  # the reference holds; the new profile starts when the stop ends
        t = self.profile_time(now)
        current = self.generator.sample(t)[0]
        self.generator.blend_time = new.blend_time
        self.generator.switch(t, self._profile(new, t, current))
        self._log.append(('info', f'profile {new.kind.value} from t = {t:.3f} s'))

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
        reference at ``now``'s frontier, as short as ``goal_speed`` and
        ``goal_acceleration`` allow.  Raises Rejected (the reason says why): unknown or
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
        duration = rest_to_rest_duration(current, target, s.goal_speed, s.goal_acceleration)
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
                      max(float(values['move_duration']), s.blend_time))
        self._goal_arrived = False

    def goal_state(self, now: float, q: Optional[Sequence[float]]) -> Tuple[str, str]:
        """Return (state, text) of the goal followed ('' when there is none).

        States: moving; settling (the reference has arrived, the arm is not yet within
        ``goal_tolerance``); arrived.  ``q``: the arm's latest positions [rad] in ``joints``
        order (None: not known).
        """
        if self._goal is None:
            return '', ''
        target, arrive = self._goal
        if now < arrive:
            return 'moving', f'moving to {_fmt(target)} rad, {arrive - now:.2f} s to go'
        if q is None:
            return 'settling', f'the reference is at {_fmt(target)} rad; no joint_states'
        err = [abs(a - b) for a, b in zip(q, target)]
        if all(e <= tol for e, tol in zip(err, self.settings.goal_tolerance)):
            self._goal_arrived = True
        if self._goal_arrived:
            return 'arrived', f'arrived at {_fmt(target)} rad (error {_fmt(err)} rad)'
        return 'settling', (f'the reference is at {_fmt(target)} rad; the arm {_fmt(err)} rad '
                            'off')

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
        self.published += 1
        return self.generator.sample(t)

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
