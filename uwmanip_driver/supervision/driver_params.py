"""The serial driver's parameters: specs, and the validated settings made from them.  Pure."""

from typing import Any, Dict, List

from uwmanip_control.core import gripper, hardware
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.joint_limits import pairs
from uwmanip_control.core.params import (Check, LIMIT_PAIRS, names, ParamSpec, SIGNS,
                                         TWO_DISTINCT_NAMES, validate_all)
from uwmanip_control.core.validation import ParameterError
from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.serial_transport import Backoff
from uwmanip_driver.supervision.driver_lifecycle import AUTOSTART_CHOICES, Lifecycle

PEAKS = hardware.PEAK_TORQUE_NM
MAX_OFFSET = p.MAX_POSITION  # [rad] a servo angle the STATE frame can carry


def _permutation(name: str, value: List[int], n: int) -> List[int]:
    if sorted(value) != list(range(p.N_JOINTS)):
        raise ParameterError(name, value, 'a permutation of [0, 1]')
    return value


PERMUTATION = Check('a permutation of [0, 1]', _permutation)

SPECS = [
    ParamSpec('port', '/dev/ttyUSB0', 'serial device; prefer a stable /dev/serial/by-id/ path',
              read_only=True),
    ParamSpec('baud', 9600, 'bit rate, 8N1', 'bit/s', 300, 4000000, read_only=True),
    ParamSpec('joints', list(hardware.JOINT_NAMES), 'joint names, in command order',
              check=TWO_DISTINCT_NAMES),
    ParamSpec('servo_ids', [0, 1], 'protocol channel of each joint (0 shoulder, 1 elbow)',
              length=p.N_JOINTS, check=PERMUTATION),
    ParamSpec('torque_limits', list(PEAKS), 'commands are clamped to these; each at most the '
              'peak of the actuator on its channel (FHA-14C 28, FHA-11C 11)', 'N m', 0.0,
              max(PEAKS), low_open=True, length=p.N_JOINTS),
    ParamSpec('estop_action', 'hold', 'what the servos do on an emergency stop (the ESTOP '
              'frame)', choices=tuple(a.name.lower() for a in p.EstopAction)),
    ParamSpec('command_timeout', 0.1, 'command silence after which the driver sends HOLD',
              's', 0.01, 10.0),
    ParamSpec('state_timeout', 0.25, 'STATE silence reported as a link fault', 's', 0.01,
              10.0),
    ParamSpec('heartbeat_period', 0.1, 'a HEARTBEAT goes out when nothing else did', 's',
              0.01, 1.0),
    ParamSpec('reconnect_initial', 0.1, 'first reconnect delay', 's', 0.01, 10.0),
    ParamSpec('reconnect_max', 5.0, 'reconnect delay cap (doubling backoff)', 's', 0.01, 60.0),
    ParamSpec('autostart', Lifecycle.INACTIVE.value, 'the lifecycle state the driver takes '
              'itself to at start: unconfigured (a lifecycle manager or ros2 lifecycle '
              'drives it), inactive (port open, VERSION checked, servos disabled; configure '
              'is retried at the reconnect backoff until the board answers), active (the '
              'servos enabled once, as after activate; the mock chain only)',
              choices=AUTOSTART_CHOICES, read_only=True),
    ParamSpec('rt_priority', 50, 'SCHED_FIFO priority of the serial reader thread; 0 = normal '
              'scheduling; needs CAP_SYS_NICE (or rtprio limits), else it warns', '-', 0, 99,
              read_only=True),
    ParamSpec('gripper_open', 0.0, 'gripper position for open', 'rad', -10.0, 10.0),
    ParamSpec('gripper_closed', 1.5, 'gripper position for closed', 'rad', -10.0, 10.0),
    ParamSpec('gripper_tolerance', gripper.DEFAULT_TOLERANCE, 'a gripper command has arrived '
              'once the board reports the gripper this close to it (gripper/status)', 'rad',
              0.0, 1.0, low_open=True),
    ParamSpec('gripper_stall_time', gripper.DEFAULT_STALL_TIME, 'a gripper command has '
              'stalled when the positions reported over this long moved less than '
              'gripper_tolerance (the board reports the gripper in STATUS, at 1 Hz: keep it '
              'above 2 reports)', 's', 2.0, 60.0),
    ParamSpec('position_offsets', [0.0, 0.0], "calibration: each joint's servo angle at its "
              'zero (the link hanging straight down), so q = direction (q_servo - offset); '
              '~/set_zero measures them', 'rad', -MAX_OFFSET, MAX_OFFSET, length=p.N_JOINTS),
    ParamSpec('directions', [1, 1], 'calibration: +1 where the servo counts the way the '
              'joint convention does (positive counter-clockwise, raising the link forward), '
              '-1 where it counts the other way; applies to position, velocity, effort and '
              'torque', length=p.N_JOINTS, check=SIGNS),
    ParamSpec('gripper_offset', 0.0, "calibration: the gripper servo's angle at gripper 0",
              'rad', -10.0, 10.0),
    ParamSpec('gripper_direction', 1, 'calibration: +1 or -1, as directions', check=SIGNS),
    ParamSpec('position_limits', description().position_limits, 'joint limits [lower1, upper1, '
              '...]: past one, torque pushing further out is refused (HOLD sent), and the arm '
              'is not enabled outside them; default: the URDF limits', 'rad',
              -MAX_OFFSET, MAX_OFFSET, check=LIMIT_PAIRS),
    ParamSpec('velocity_limits', [hardware.MAX_SPEED_RAD_S] * p.N_JOINTS, 'beyond it a joint '
              'makes the driver send HOLD and report ERROR until ~/clear_faults; at most the '
              "actuators' 58 r/min", 'rad/s', 0.0, hardware.MAX_SPEED_RAD_S, low_open=True,
              length=p.N_JOINTS),
]
NAMES = names(SPECS)


class Settings:
    """Validated serial-driver settings built from parameter values (ParameterError if not)."""

    def __init__(self, values: Dict[str, Any]) -> None:
        v = validate_all(SPECS, values)
        self.values = v
        self.joints: List[str] = v['joints']
        self.servo_ids: List[int] = v['servo_ids']
        lim = v['torque_limits']
        peaks = [PEAKS[ch] for ch in self.servo_ids]
        if any(x > peak for x, peak in zip(lim, peaks)):
            raise ParameterError('torque_limits', lim, f'each at most the peak of the '
                                 f'actuator on its channel = {peaks} N m')
        self.torque_limits: List[float] = lim
        self.command_timeout: float = v['command_timeout']
        self.state_timeout: float = v['state_timeout']
        self.heartbeat_period: float = v['heartbeat_period']
        if v['reconnect_initial'] > v['reconnect_max']:
            raise ParameterError('reconnect_initial', v['reconnect_initial'],
                                 f'at most reconnect_max = {v["reconnect_max"]} s')
        self.backoff = Backoff(v['reconnect_initial'], v['reconnect_max'])
        self.autostart = Lifecycle(v['autostart'])
        self.estop_action = p.EstopAction[v['estop_action'].upper()]
        self.rt_priority: int = v['rt_priority']
        self.gripper_open: float = v['gripper_open']
        self.gripper_closed: float = v['gripper_closed']
        self.gripper_tolerance: float = v['gripper_tolerance']
        self.gripper_stall_time: float = v['gripper_stall_time']
        self.position_offsets: List[float] = v['position_offsets']
        self.directions: List[int] = v['directions']
        self.gripper_offset: float = v['gripper_offset']
        self.gripper_direction: int = v['gripper_direction']
        self.position_limits = pairs(v['position_limits'])
        self.velocity_limits: List[float] = v['velocity_limits']
        self.port: str = v['port']
        self.baud: int = v['baud']
