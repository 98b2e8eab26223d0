"""The controller's parameters: specs, and the validated settings made from them.  Pure."""

import math
from typing import Any, Dict, List

from uwmanip_control.core import hardware
from uwmanip_control.core.params import names, ParamSpec
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.core.validation import distinct_names, in_range, ParameterError

GAINS = ('c', 'k1', 'k2', 'k3', 'alpha', 'delta', 'epsilon', 'mbar', 'torque_limits')

SPECS = [
    ParamSpec('joints', list(hardware.JOINT_NAMES), 'joint names, in command order; changing them '
              'restarts the controller'),
    ParamSpec('law', 'tde_nrlsmc', 'control law: smc | nrlsmc | tde_smc | tde_nrlsmc'),
    ParamSpec('c', 5.0, 'sliding-surface slope c, > 0', '1/s', scalar_or_array=True),
    ParamSpec('k1', 3.0, 'NRL power-term gain k1, > 0', 'rad/s^2', scalar_or_array=True),
    ParamSpec('k2', 6.0, 'NRL tanh-term gain k2, > 0', 'rad/s^2', scalar_or_array=True),
    ParamSpec('k3', 0.0, 'linear reaching gain k3 (k in the paper), >= 0', '1/s^2',
              scalar_or_array=True),
    ParamSpec('alpha', 0.5, 'exponent of fin, > 0', '-', scalar_or_array=True),
    ParamSpec('delta', 0.01, 'boundary layer of fin, in (0, 1)', 'rad/s', scalar_or_array=True),
    ParamSpec('epsilon', 5.0, 'sign-law gain (smc, tde_smc), >= 0', 'rad/s^2',
              scalar_or_array=True),
    ParamSpec('mbar', [0.1, 0.1], 'TDE inertia Mbar (diagonal), > 0', 'kg m^2',
              scalar_or_array=True),
    ParamSpec('torque_limits', list(hardware.PEAK_TORQUE_NM),
              'saturation per joint, > 0 (FHA-14C/11C peaks)',
              'N m', scalar_or_array=True),
    ParamSpec('delay_samples', 1, 'TDE delay lambda', 'samples', 1, 1000),
    ParamSpec('accel_cutoff_hz', 0.0, 'low-pass cutoff of the TDE acceleration, 0 = off', 'Hz',
              0.0, 10000.0),
    ParamSpec('tde_torque_source', 'effort', 'torque that TDE pairs with each measured '
              'acceleration: effort (JointState.effort, the torque the arm applied; falls back '
              'to command when absent) | command (own past saturated commands)'),
    ParamSpec('feedback_timeout', 0.1, 'joint_states silence that stops commanding and '
              'restarts TDE', 's', 0.001, 10.0),
    ParamSpec('reference_timeout', 0.5, 'reference silence after which the last point is held '
              'with zero velocity and acceleration', 's', 0.001, 3600.0),
    ParamSpec('blend_time', 0.2, 'time constant of the bumpless transfer on law/gain changes',
              's', 0.0, 10.0),
    ParamSpec('inertia_bounds', [b for pair in hardware.INERTIA_BOUNDS_KGM2 for b in pair],
              'effective joint inertia range '
              '[min1, max1, min2, max2, ...] for the discrete-time check; empty = unknown',
              'kg m^2'),
    ParamSpec('check_latency', 0.0, 'sample-to-torque latency assumed by the discrete-time '
              'check in the diagnostics (0.0286 on the 9600 bps link)', 's', 0.0, 1.0),
    ParamSpec('publish_study_topics', True, 'publish ~/reference, ~/error, ~/sliding_surface, '
              '~/tde_estimate, ~/torque_command and ~/torque_applied'),
]
NAMES = names(SPECS)


class Settings:
    """Validated node settings built from parameter values."""

    def __init__(self, values: Dict[str, Any]) -> None:
        self.joints: List[str] = distinct_names('joints', values['joints'])
        n = len(self.joints)
        law = Law.parse(values['law'])
        gains = {g: values[g] for g in GAINS}
        for g, v in gains.items():
            if isinstance(v, list) and len(v) == 1:
                gains[g] = v[0]
        delay = values['delay_samples']
        self.feedback_timeout = in_range('feedback_timeout', values['feedback_timeout'], 0.0,
                                         10.0, low_open=True)
        self.reference_timeout = in_range('reference_timeout', values['reference_timeout'],
                                          0.0, 3600.0, low_open=True)
        self.config = ControllerConfig.create(
            n, law=law, delay_samples=delay, accel_cutoff_hz=values['accel_cutoff_hz'],
            max_gap=self.feedback_timeout, blend_time=values['blend_time'], **gains)
        bounds = [float(x) for x in values['inertia_bounds']]
        if bounds and (len(bounds) != 2 * n or any(not (math.isfinite(b) and b > 0.0)
                                                   for b in bounds)
                       or any(bounds[2 * i] > bounds[2 * i + 1] for i in range(n))):
            raise ParameterError('inertia_bounds', bounds, f'empty or {2 * n} positive numbers '
                                 '[min1, max1, ...] with min <= max')
        self.inertia_bounds = [(bounds[2 * i], bounds[2 * i + 1]) for i in range(n)] \
            if bounds else None
        self.publish_study = bool(values['publish_study_topics'])
        self.check_latency = in_range('check_latency', values['check_latency'], 0.0, 1.0)
        if values['tde_torque_source'] not in ('effort', 'command'):
            raise ParameterError('tde_torque_source', values['tde_torque_source'],
                                 'effort or command')
        self.use_effort = values['tde_torque_source'] == 'effort'
