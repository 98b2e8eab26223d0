"""The controller's parameters: specs, and the validated settings made from them.  Pure.

Every rule lives in its spec (``core.params``); ``Settings`` validates all values against
them, adds the rules that span parameters, and builds the law's ControllerConfig.
"""

from dataclasses import replace
from typing import Any, Dict, List

from uwmanip_control.core import hardware
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.joint_limits import pairs, SoftLimits
from uwmanip_control.core.params import (Check, DISTINCT_NAMES, LIMIT_PAIRS, names, ParamSpec,
                                         validate_all)
from uwmanip_control.core.params_file import load_settings
from uwmanip_control.core.sliding_mode import ControllerConfig, LAW_SPEC, LAW_SPECS
from uwmanip_control.core.validation import ParameterError

PEAKS = hardware.PEAK_TORQUE_NM
ARM = description()  # config/uwmanip.urdf: the soft limits and their gains


def _inertia_bounds(name: str, value: List[float], n: int) -> List[float]:
    if value and (len(value) != 2 * n or any(not b > 0.0 for b in value)
                  or any(value[2 * i] > value[2 * i + 1] for i in range(n))):
        raise ParameterError(name, value, f'empty or {2 * n} positive numbers '
                                          '[min1, max1, ...] with min <= max')
    return value


INERTIA_BOUNDS = Check('empty, or 2 positive numbers per joint [min1, max1, ...], min <= max',
                       _inertia_bounds)


def joint_peaks(joints: List[str]) -> List[float]:
    """Each joint's actuator peak [N m]: by its name in the URDF, else by its position."""
    by_name = {j.name: j.effort for j in ARM.joints}
    return [by_name.get(j, PEAKS[i] if i < len(PEAKS) else min(PEAKS))
            for i, j in enumerate(joints)]


SPECS = [
    ParamSpec('joints', list(hardware.JOINT_NAMES), 'joint names, in command order; changing '
              'them restarts the controller', check=DISTINCT_NAMES),
    *[spec for spec in LAW_SPECS if spec.name not in ('max_gap', 'blend_time')],
    ParamSpec('tde_torque_source', 'effort', 'torque that TDE pairs with each measured '
              'acceleration: effort (JointState.effort, the torque the arm applied; falls back '
              'to command when absent) or command (own past saturated commands)',
              choices=('effort', 'command')),
    replace(LAW_SPEC['max_gap'], name='feedback_timeout', description='joint_states silence '
            "that stops commanding and restarts TDE (the law's max_gap)"),
    ParamSpec('max_sample_age', 0.1, 'a joint_states sample older than this at receipt (the '
              'wall clock minus its stamp) gets no command: the backlog a host stall leaves '
              'is skipped, never answered late; 0 = off; not checked under use_sim_time', 's',
              0.0, 10.0),
    ParamSpec('reference_timeout', 0.5, 'reference silence reported as a timeout (WARN); the '
              'reference has come to rest by then', 's', 0.001, 3600.0),
    ParamSpec('reference_horizon', 0.1, 'a reference point that arrived at or after its time '
              '(a stream stamped as published) is extrapolated at most this long past it, '
              'second order, before the reference stops; before the first point, at most this '
              'far back; 0 = no extrapolation, the last point held', 's', 0.0, 1.0),
    ParamSpec('reference_stall', 0.1, 'no reference point for this long (the steady clock; '
              'the ROS clock under use_sim_time, as reference_timeout): the '
              'reference slows along the points it has (the plan published ahead) to rest at '
              'the last one; a stream that comes back is joined', 's', 0.0, 10.0,
              low_open=True),
    ParamSpec('reference_stop_distance', 0.03, 'a stream that stops: the reference stops '
              'smoothly (jerk continuous) at most this far past its last point, in at most 1 s '
              '(the preview and the law see the same stop)', 'rad', 0.0, 1.0),
    LAW_SPEC['blend_time'],
    ParamSpec('join_speed', 0.3, 'joining the reference onto a stream (the first point, one '
              'after a timeout) or from the measured state when torque begins to act '
              '(enable, a hold, a fault or an e-stop ended): the offset moves at most this '
              'fast', 'rad/s', 0.0, hardware.MAX_SPEED_RAD_S, low_open=True),
    ParamSpec('join_acceleration', 1.0, "the join's offset accelerates at most this much",
              'rad/s^2', 0.0, hardware.MAX_REFERENCE_ACCEL, low_open=True),
    ParamSpec('join_from_arm', True, 'when torque begins to act (start-up, enable, a hold, a '
              'fault or an e-stop ended) and for the first reference, join the reference from '
              'where the arm is; false takes the reference as it comes, so the law reaches '
              "from the whole error as in the paper's simulations (Section 4, the lockstep "
              'mock): never on the real arm'),
    ParamSpec('require_arm_state', True, "command only while the arm's side (serial_driver, "
              "mock_hardware) reports on servo_modes that every joint's torque acts, and has "
              'said on emergency_stop/active whether a stop is latched; false only for a '
              'simulator that publishes neither'),
    ParamSpec('inertia_bounds', [b for pair in hardware.INERTIA_BOUNDS_KGM2 for b in pair],
              'effective joint inertia range for the discrete-time check; empty = unknown',
              'kg m^2', check=INERTIA_BOUNDS),
    ParamSpec('allow_unstable_gains', False, 'run gains the discrete-time check calls '
              'UNSTABLE at the measured sample period (refused otherwise: no command at '
              'start-up, and a runtime change refused); only for a study of instability'),
    ParamSpec('check_latency', 0.0, 'sample-to-torque latency assumed by the discrete-time '
              'check in the diagnostics (0.0286 on the 9600 bps link)', 's', 0.0, 1.0),
    ParamSpec('position_limits', ARM.soft_limits, 'soft position limits [lower1, upper1, ...]: '
              'the reference is clamped into them, and the soft-limit band (doc/safety.md, '
              'joint limits) cuts outward torque there; default: the URDF soft limits', 'rad',
              -hardware.MAX_POSITION_RAD, hardware.MAX_POSITION_RAD, check=LIMIT_PAIRS),
    ParamSpec('soft_limit_k_position', ARM.joints[0].k_position, 'soft-limit band: position '
              'gain k_p (the URDF safety_controller k_position)', '1/s', 0.0, 1000.0,
              low_open=True),
    ParamSpec('soft_limit_k_velocity', ARM.joints[0].k_velocity, 'soft-limit band: velocity '
              'gain k_v (the URDF safety_controller k_velocity)', 'N m s/rad', 0.0, 10000.0,
              low_open=True),
    ParamSpec('publish_study_topics', True, 'publish ~/reference, ~/reference_joint_states, '
              '~/error, ~/sliding_surface, '
              '~/tde_estimate, ~/torque_command and ~/torque_applied'),
]
NAMES = names(SPECS)


class Settings:
    """Validated controller settings built from parameter values (ParameterError if not)."""

    def __init__(self, values: Dict[str, Any]) -> None:
        v = validate_all(SPECS, values)
        self.values = v
        self.joints: List[str] = v['joints']
        n = len(self.joints)
        self.feedback_timeout: float = v['feedback_timeout']
        self.max_sample_age: float = v['max_sample_age']
        self.reference_timeout: float = v['reference_timeout']
        self.reference_horizon: float = v['reference_horizon']
        self.reference_stop_distance: float = v['reference_stop_distance']
        self.reference_stall: float = v['reference_stall']
        self.blend_time: float = v['blend_time']
        self.join_speed: float = v['join_speed']
        self.join_acceleration: float = v['join_acceleration']
        self.require_arm_state: bool = v['require_arm_state']
        self.join_from_arm: bool = v['join_from_arm']
        peaks = joint_peaks(self.joints)
        over = [(j, x, pk) for j, x, pk in zip(self.joints, v['torque_limits'], peaks) if x > pk]
        if over:
            j, x, pk = over[0]
            raise ParameterError('torque_limits', v['torque_limits'], f'{j} at most {pk:g} N m, '
                                 "the peak of its actuator (by name from the URDF)")
        self.config = ControllerConfig.from_valid(n, {**v, 'max_gap': self.feedback_timeout})
        bounds = v['inertia_bounds']
        self.inertia_bounds = [(bounds[2 * i], bounds[2 * i + 1]) for i in range(n)] \
            if bounds else None
        self.publish_study: bool = v['publish_study_topics']
        self.check_latency: float = v['check_latency']
        self.allow_unstable: bool = v['allow_unstable_gains']
        self.use_effort = v['tde_torque_source'] == 'effort'
        self.soft_limits = SoftLimits(tuple(pairs(v['position_limits'])),
                                      v['soft_limit_k_position'], v['soft_limit_k_velocity'],
                                      hardware.MAX_SPEED_RAD_S)


def from_yaml(path: str) -> Settings:
    """Load the controller's settings from a params file, as the node loads them."""
    return load_settings(path, 'controller', SPECS, Settings)
