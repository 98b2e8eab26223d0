"""The serial driver's parameters: specs, and the validated settings made from them.  Pure."""

from typing import Any, Dict

from uwmanip_control.core import hardware
from uwmanip_control.core.params import names, ParamSpec
from uwmanip_control.core.validation import distinct_names, in_range, ParameterError
from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.serial_transport import Backoff

SPECS = [
    ParamSpec('port', '/dev/ttyUSB0', 'serial device; prefer a stable /dev/serial/by-id/ path',
              read_only=True),
    ParamSpec('baud', 9600, 'bit rate, 8N1', 'bit/s', 300, 4000000, read_only=True),
    ParamSpec('joints', list(hardware.JOINT_NAMES), 'joint names, in command order'),
    ParamSpec('servo_ids', [0, 1], 'protocol channel of each joint (0 shoulder, 1 elbow)'),
    ParamSpec('torque_limits', list(hardware.PEAK_TORQUE_NM),
              'commands are clamped to these; at most each actuator peak (FHA-14C/11C)',
              'N m'),
    ParamSpec('command_timeout', 0.1, 'command silence after which the driver sends HOLD',
              's', 0.01, 10.0),
    ParamSpec('state_timeout', 0.25, 'STATE silence reported as a link fault', 's', 0.01,
              10.0),
    ParamSpec('heartbeat_period', 0.1, 'a HEARTBEAT goes out when nothing else did', 's',
              0.01, 1.0),
    ParamSpec('reconnect_initial', 0.1, 'first reconnect delay', 's', 0.01, 10.0),
    ParamSpec('reconnect_max', 5.0, 'reconnect delay cap (doubling backoff)', 's', 0.01, 60.0),
    ParamSpec('enable_on_start', True, 'send ENABLE when the link comes up'),
    ParamSpec('rt_priority', 50, 'SCHED_FIFO priority of the serial reader thread; 0 = normal '
              'scheduling; needs CAP_SYS_NICE (or rtprio limits), else it warns', '-', 0, 99,
              read_only=True),
    ParamSpec('gripper_open', 0.0, 'gripper position for open', 'rad', -10.0, 10.0),
    ParamSpec('gripper_closed', 1.5, 'gripper position for closed', 'rad', -10.0, 10.0),
]
NAMES = names(SPECS)


class Settings:
    """Validated serial-driver settings built from parameter values."""

    def __init__(self, values: Dict[str, Any]) -> None:
        self.joints = distinct_names('joints', values['joints'], p.N_JOINTS)
        ids = list(values['servo_ids'])
        if sorted(ids) != list(range(p.N_JOINTS)):
            raise ParameterError('servo_ids', ids, 'a permutation of [0, 1]')
        self.servo_ids = ids
        lim = [float(x) for x in values['torque_limits']]
        peaks = [hardware.PEAK_TORQUE_NM[ch] for ch in ids]
        if len(lim) != p.N_JOINTS or any(not (0.0 < x <= peak) for x, peak in zip(lim, peaks)):
            raise ParameterError('torque_limits', lim, f'{p.N_JOINTS} values, each in (0, the '
                                 f'actuator peak] = {peaks} N m')
        self.torque_limits = lim
        self.command_timeout = in_range('command_timeout', values['command_timeout'],
                                        0.0, 10.0, low_open=True)
        self.state_timeout = float(values['state_timeout'])
        self.heartbeat_period = float(values['heartbeat_period'])
        self.backoff = Backoff(float(values['reconnect_initial']),
                               float(values['reconnect_max']))
        self.enable_on_start = bool(values['enable_on_start'])
        self.rt_priority = int(values['rt_priority'])
        self.gripper_open = float(values['gripper_open'])
        self.gripper_closed = float(values['gripper_closed'])
        self.port = values['port']
        self.baud = int(values['baud'])
