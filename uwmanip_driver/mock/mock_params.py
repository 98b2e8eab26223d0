"""The mock arm's parameters: specs, and the validated settings made from them.  Pure."""

from typing import Any, Dict

from uwmanip_control.core import hardware
from uwmanip_control.core.params import names, ParamSpec, TWO_DISTINCT_NAMES, validate_all
from uwmanip_driver.mock.mock_arm import MockSettings, sway_parameters, wave_parameters
from uwmanip_driver.mock.plant import Uncertainty
from uwmanip_driver.mock.pty_link import LinkFaults
from uwmanip_driver.mock.servo_hold import HoldGains
from uwmanip_driver.mock.waves import Spectrum

MODES = ('realtime', 'lockstep')
MAX_ANGLE = hardware.MAX_POSITION_RAD

SPECS = [
    ParamSpec('joints', list(hardware.JOINT_NAMES), 'joint names (shoulder, elbow)',
              read_only=True, check=TWO_DISTINCT_NAMES),
    ParamSpec('mode', 'realtime', 'realtime, or lockstep (simulated time, publishes /clock)',
              read_only=True, choices=MODES),
    ParamSpec('rate_hz', 1000.0, 'plant step and joint_states rate', 'Hz', 1.0, 10000.0,
              read_only=True),
    ParamSpec('lockstep_timeout', 0.05, 'lockstep: wall time to wait for a command before '
              'stepping anyway', 's', 0.001, 10.0),
    ParamSpec('estop_action', 'hold', 'topic mode: what the servos do on an emergency stop',
              choices=('hold', 'disable')),
    ParamSpec('command_timeout', 0.1, 'command silence after which the servos hold position',
              's', 0.001, 10.0),
    ParamSpec('initial_positions', [0.01, 0.01], 'initial joint angles, 0 = hanging down',
              'rad', -MAX_ANGLE, MAX_ANGLE, length=2),
    ParamSpec('torque_limits', list(hardware.PEAK_TORQUE_NM),
              'actuator saturation, at most each actuator peak (FHA-14C/11C-100)', 'N m', 0.0,
              hardware.PEAK_TORQUE_NM, low_open=True, length=2),
    ParamSpec('waves_enabled', True, 'simulate irregular waves'),
    ParamSpec('wave_height', 0.2, 'significant wave height Hs (sea state 2: 0.1-0.5)', 'm',
              0.0, 20.0),
    ParamSpec('wave_period', 3.0, 'peak period Tp', 's', 0.1, 30.0),
    ParamSpec('wave_depth', 1.0, 'depth of the arm base below the surface', 'm', 0.0, 1000.0),
    ParamSpec('wave_bands', 50, 'number of frequency bands', '-', 1, 10000),
    ParamSpec('wave_seed', 1, 'seed of the random wave phases', '-', 0, 2 ** 31 - 1),
    ParamSpec('wave_spectrum', 'jonswap', 'wave spectrum: JONSWAP or Pierson-Moskowitz',
              choices=tuple(x.value for x in Spectrum)),
    ParamSpec('sway_amplitude', 0.0, "the vehicle's horizontal sway in the arm's plane, "
              'x_b = A sin(2 pi f t) (a tethered vehicle rocked by the waves); 0 = fixed base',
              'm', 0.0, 1.0),
    ParamSpec('sway_frequency', 1.5, 'frequency f of the sway (Section 5: the peak wave '
              'frequency)', 'Hz', 0.0, 20.0, low_open=True),
    ParamSpec('uncertainty', [0.1, 0.1, -0.1, 0.2], 'true-plant errors [dM, dC, dD, dG] '
              '(Section 4.3)', '-', -0.9, 1.0, length=4),
    ParamSpec('position_noise', 0.0, 'std of position noise', 'rad', 0.0, 1.0),
    ParamSpec('velocity_noise', 0.0, 'std of velocity noise', 'rad/s', 0.0, 10.0),
    ParamSpec('quantise_encoder', False, 'round positions to 800,000 counts/rev'),
    ParamSpec('noise_seed', 0, 'seed of the sensor noise', '-', 0, 2 ** 31 - 1),
    ParamSpec('hold_kp', 300.0, 'servo hold stiffness', 'N m/rad', 0.0, 1e5),
    ParamSpec('hold_kd', 20.0, 'servo hold damping', 'N m s/rad', 0.0, 1e4),
    ParamSpec('hold_ki', 600.0, 'servo hold integral gain', 'N m/(rad s)', 0.0, 1e6),
    ParamSpec('rt_priority', 50, 'real time: SCHED_FIFO priority of the 1 kHz thread, as '
              'ros2_control uses; 0 = normal scheduling; needs CAP_SYS_NICE (or rtprio limits), '
              'else it warns and runs normally', '-', 0, 99, read_only=True),
    ParamSpec('gripper_object_at', -1.0, 'an object between the gripper jaws: a closing '
              'gripper stops at this position [rad], short of its target (the host sees a '
              'stall); < 0: none', 'rad', -1.0, 10.0),
    ParamSpec('serial_port', '', 'serial mode: path of the pty link to create; empty = topics',
              read_only=True),
    ParamSpec('baud', 9600, 'serial mode: bit rate the firmware paces its bytes at', 'bit/s',
              300, 4000000, read_only=True),
    ParamSpec('fault_garbage_prob', 0.0, 'serial mode: chance per frame of 1-20 garbage '
              'bytes before it', '-', 0.0, 1.0),
    ParamSpec('fault_bitflip_prob', 0.0, 'serial mode: chance per frame of one flipped bit',
              '-', 0.0, 1.0),
    ParamSpec('fault_drop_prob', 0.0, 'serial mode: chance per frame that it is not sent',
              '-', 0.0, 0.99),
    ParamSpec('fault_stall', False, 'serial mode: stop sending and reading (a stalled link)'),
    ParamSpec('fault_disconnect_s', 1.0, 'serial mode: how long ~/disconnect unplugs the '
              'device', 's', 0.0, 60.0),
]
NAMES = names(SPECS)


class Settings:
    """Validated mock settings built from parameter values (ParameterError if not)."""

    def __init__(self, values: Dict[str, Any]) -> None:
        v = validate_all(SPECS, values)
        self.values = v
        self.mode: str = v['mode']
        self.estop_action: str = v['estop_action']
        self.joints = v['joints']
        self.rate_hz: float = v['rate_hz']
        self.lockstep_timeout: float = v['lockstep_timeout']
        waves = wave_parameters(v['waves_enabled'], v['wave_height'], v['wave_period'],
                                v['wave_depth'], v['wave_bands'], v['wave_seed'],
                                v['wave_spectrum'])
        self.arm = MockSettings(
            initial_positions=tuple(v['initial_positions']),
            torque_limits=tuple(v['torque_limits']),
            waves=waves, sway=sway_parameters(v['sway_amplitude'], v['sway_frequency']),
            uncertainty=Uncertainty(*v['uncertainty']),
            command_timeout=v['command_timeout'],
            position_noise=v['position_noise'], velocity_noise=v['velocity_noise'],
            quantise_encoder=v['quantise_encoder'], noise_seed=v['noise_seed'],
            hold=HoldGains(v['hold_kp'], v['hold_kd'], v['hold_ki']))
        self.arm.validate()
        self.rt_priority: int = v['rt_priority']
        self.serial_port: str = v['serial_port']
        self.faults = LinkFaults(v['fault_garbage_prob'], v['fault_bitflip_prob'],
                                 v['fault_drop_prob'], v['fault_stall'])
        self.disconnect_s: float = v['fault_disconnect_s']
        self.baud: int = v['baud']
        self.gripper_object_at = v['gripper_object_at'] if v['gripper_object_at'] >= 0.0 \
            else None
