"""The trajectory node's parameters: specs, and the validated settings made from them.  Pure."""

import math
from typing import Any, Dict, Tuple

from uwmanip_control.core import hardware
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.joint_limits import pairs
from uwmanip_control.core.kinematics import Elbow
from uwmanip_control.core.params import (DISTINCT_NAMES, LIMIT_PAIRS, names, ParamSpec,
                                         validate_all)
from uwmanip_control.core.trajectory import ProfileKind, setpoint_from, sine_from, StartFrom
from uwmanip_control.core.validation import ParameterError

TWO_PI = 2.0 * math.pi

SPECS = [
    ParamSpec('joints', list(hardware.JOINT_NAMES), 'joint names of the reference',
              check=DISTINCT_NAMES),
    ParamSpec('profile', ProfileKind.SINE.value, 'reference profile',
              choices=tuple(k.value for k in ProfileKind)),
    ParamSpec('amplitude', [0.6, 0.2], 'sine amplitude', 'rad', 0.0, TWO_PI, per_joint=True),
    ParamSpec('frequency', 1.0, 'sine angular frequency', 'rad/s', 0.0, 100.0,
              per_joint=True),
    ParamSpec('phase', -10.0, 'sine phase: q = offset + amplitude sin(frequency t + phase)',
              'rad', -1e6, 1e6, per_joint=True),
    ParamSpec('offset', 0.0, 'sine offset', 'rad', -TWO_PI, TWO_PI, per_joint=True),
    ParamSpec('target', [math.pi / 2, math.pi / 2], 'setpoint target', 'rad', -TWO_PI, TWO_PI,
              per_joint=True),
    ParamSpec('move_duration', 2.0, 'duration of the quintic setpoint move', 's', 0.0, 3600.0),
    ParamSpec('rate_hz', 100.0, 'publication rate', 'Hz', 0.1, 10000.0),
    ParamSpec('lookahead', 0.5, "each point is published this long before its time (the "
              "message's stamp plus the point's time_from_start): the controller's preview "
              '(reference_lead_time) then sees the plan instead of an extrapolation, and a '
              'stream that stops ends at a point of the plan; keep it at or above the longest '
              "preview plus the controller's reference_stall and a few sample periods", 's',
              0.0, 0.8, read_only=True),
    ParamSpec('blend_time', 1.0, 'blend time of profile changes', 's', 0.0, 3600.0),
    ParamSpec('start_time', -1.0, 'clock time of t = 0 of the profile; < 0: the first tick '
              '(fixed at start: a new t = 0 would jump the reference)', 's', -1.0, 1e12,
              read_only=True),
    ParamSpec('position_limits', description().soft_limits, 'the range every profile and target '
              'must stay in [lower1, upper1, ...]; a change leaving it is refused; default: '
              'the URDF soft limits', 'rad', -hardware.MAX_POSITION_RAD,
              hardware.MAX_POSITION_RAD, check=LIMIT_PAIRS),
    ParamSpec('start_from', StartFrom.PROFILE.value,
              'where the reference begins: profile = the profile at t = 0; reference = the '
              'point the controller holds (controller/reference), blended into the profile '
              'over blend_time, so a restarted node joins with no step',
              choices=tuple(k.value for k in StartFrom), read_only=True),
    ParamSpec('start_wait', 2.0, 'start_from reference: how long to wait for the '
              "controller's reference before starting from the profile (warned)", 's', 0.0,
              60.0, read_only=True),
    ParamSpec('speed_limits', 0.5, 'no joint of a goal or a trajectory moves faster: a goal '
              "(~/goal, ~/tool_goal) is planned at it, a trajectory (~/joint_trajectory) "
              "beyond it is refused; at most the actuators' 58 r/min", 'rad/s', 0.0,
              hardware.MAX_SPEED_RAD_S, low_open=True, per_joint=True),
    ParamSpec('acceleration_limits', 1.0, 'no joint of a goal or a trajectory accelerates '
              'more (planned at, or refused beyond, as speed_limits)', 'rad/s^2', 0.0, 100.0,
              low_open=True, per_joint=True),
    ParamSpec('goal_tolerance', 0.02, 'a goal or a trajectory has arrived once its move has '
              'ended and every joint (joint_states) is this close to its last point', 'rad',
              0.0, 1.0, low_open=True, per_joint=True),
    ParamSpec('jog_speed', 0.2, 'a jog (~/jog, ~/jog_tool) moves no joint faster (nor '
              'faster than speed_limits)', 'rad/s', 0.0, hardware.MAX_SPEED_RAD_S,
              low_open=True, per_joint=True),
    ParamSpec('jog_tool_speed', 0.05, 'a tool jog (~/jog_tool) moves the tool point no '
              'faster', 'm/s', 0.0, 1.0, low_open=True),
    ParamSpec('jog_timeout', 0.2, 'the deadman: a jog holds this long after its latest '
              'message, then the reference comes to rest smoothly', 's', 0.01, 5.0),
    ParamSpec('jog_tool_stamped', False, '~/jog_tool takes geometry_msgs/TwistStamped '
              'instead of Twist (what teleop_twist_joy publishes with publish_stamped_twist)',
              read_only=True),
    ParamSpec('elbow', Elbow.NEAREST.value, 'the inverse solution of a tool goal: positive '
              '(q2 > 0), negative (q2 < 0), or the one nearer the current reference',
              choices=tuple(e.value for e in Elbow)),
]
NAMES = names(SPECS)


class Settings:
    """Validated trajectory settings built from parameter values (ParameterError if not)."""

    def __init__(self, values: Dict[str, Any]) -> None:
        v = validate_all(SPECS, values)
        self.values = v
        self.joints = v['joints']
        n = len(self.joints)
        self.kind = ProfileKind.parse(v['profile'])
        self.sine = sine_from(n, v['amplitude'], v['frequency'], v['phase'], v['offset'])
        self.setpoint = setpoint_from([0.0] * n, v['target'], v['move_duration'], 0.0)
        self.rate_hz: float = v['rate_hz']
        self.lookahead: float = v['lookahead']
        self.blend_time: float = v['blend_time']
        self.start_time: float = v['start_time']
        self.start_from = StartFrom(v['start_from'])
        self.position_limits = pairs(v['position_limits'])
        self._check_limits()
        self.start_wait: float = v['start_wait']
        self.speed_limits: Tuple[float, ...] = v['speed_limits']  # per joint (validate_all's)
        self.acceleration_limits: Tuple[float, ...] = v['acceleration_limits']
        self.goal_tolerance: Tuple[float, ...] = v['goal_tolerance']
        self.elbow = Elbow(v['elbow'])
        self.jog_speed: Tuple[float, ...] = tuple(
            min(a, b) for a, b in zip(v['jog_speed'], self.speed_limits))
        self.jog_tool_speed: float = v['jog_tool_speed']
        self.jog_timeout: float = v['jog_timeout']
        self.jog_tool_stamped: bool = v['jog_tool_stamped']

    def _check_limits(self) -> None:
        """Refuse a sine or a target that leaves ``position_limits``."""
        for i, (lo, hi) in enumerate(self.position_limits):
            sine = self.sine
            low = sine.offset[i] - sine.amplitude[i]
            high = sine.offset[i] + sine.amplitude[i]
            if low < lo or high > hi:
                raise ParameterError('amplitude', list(sine.amplitude),
                                     f'a sine inside position_limits (joint {i + 1} would '
                                     f'span [{low:.4g}, {high:.4g}] rad, beyond [{lo:g}, '
                                     f'{hi:g}])')
            target = self.setpoint.target[i]
            if not lo <= target <= hi:
                raise ParameterError('target', list(self.setpoint.target),
                                     f'inside position_limits (joint {i + 1}: [{lo:g}, '
                                     f'{hi:g}] rad)')
