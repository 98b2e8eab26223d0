"""Parameters through AsyncParameterClient (the services `ros2 param` calls), YAML, read-only."""

import math
import os

import pytest
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from ros_harness import connect, FakeArm, set_params
from uwmanip_control.controller_node import ControllerNode
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.core.validation import ParameterError
from uwmanip_control.ros.qos import PARAMETERS_QOS
from uwmanip_control.trajectory_node import TrajectoryNode
from uwmanip_driver.mock.mock_hardware_node import MockHardwareNode

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


def test_valid_gains_are_applied_and_change_the_torque(harness):
    # No join from the arm: the law gets the reference as sent, its torque the formula's.
    ctrl = harness.add(ControllerNode, {'law': 'nrlsmc', 'blend_time': 0.0,
                                        'join_from_arm': False})
    arm = FakeArm(harness)
    connect(harness, arm, ctrl)
    arm.reference((0.5, 0.5))
    harness.spin_until(lambda: ctrl.has_reference, 5.0)
    before = arm.exchange()
    client = AsyncParameterClient(arm.node, 'controller')
    # (a reference preview leaves a reference that stands still where it is)
    results = set_params(harness, client, [Parameter('k2', value=12.0),
                                           Parameter('mbar', value=[0.2, 0.1]),
                                           Parameter('reference_lead_time', value=[0.05, 0.2])])
    assert all(r.successful for r in results)
    assert ctrl.core.config.k2 == (12.0, 12.0) and ctrl.core.config.mbar == (0.2, 0.1)
    assert ctrl.core.config.reference_lead_time == (0.05, 0.2)
    after = arm.exchange()
    s1 = 5.0 * (0.5 - 0.3)
    r_old = 3.0 * math.sqrt(s1) + 6.0 * math.tanh(s1)
    r_new = 3.0 * math.sqrt(s1) + 12.0 * math.tanh(s1)
    assert before[0] == pytest.approx(0.1 * r_old, rel=1e-6)
    assert after[0] == pytest.approx(0.2 * r_new, rel=1e-6)


@pytest.mark.parametrize('name,value,reason', [
    ('k1', -1.0, 'k1[0]=-1.0 is invalid: must be in (0, inf)'),
    ('delta', 1.5, 'delta[0]=1.5 is invalid: must be in (0, 1)'),
    ('law', 'pid', "law='pid' is invalid: must be one of smc, nrlsmc, tde_smc, tde_nrlsmc"),
    ('mbar', [0.1, 0.1, 0.1], 'exactly 2 numbers (one per joint)'),
    ('c', math.nan, 'c[0]=nan is invalid: must be a finite number in (0, inf)'),
    ('torque_limits', [28.0, 12.0], 'joint2 at most 11 N m, the peak of its actuator'),
    ('torque_limits', [28.0], 'exactly 2 numbers (one per joint)'),
    ('torque_limits', [28.0, 0.0], 'torque_limits[1]=0.0 is invalid'),
    ('delay_samples', 0, 'out of range'),
    ('inertia_bounds', [1.0, 0.5, 0.1, 0.2], 'min <= max'),
    ('reference_lead_time', [0.1, 1.5], 'reference_lead_time[1]=1.5 is invalid: must be in '
     '[0, 1]'),
])
def test_invalid_values_are_rejected_with_their_rule(harness, name, value, reason):
    ctrl = harness.add(ControllerNode)
    probe = harness.node('probe')
    before = ctrl.core.config
    client = AsyncParameterClient(probe, 'controller')
    (result,) = set_params(harness, client, [Parameter(name, value=value)])
    assert not result.successful
    assert reason in result.reason
    assert ctrl.core.config == before  # the running law never saw it


def test_a_change_of_k1_is_validated_once(harness, monkeypatch):
    """``ros2 param set /controller k1 ...``: the rule of k1 runs once, in the check; the
    settings it made are what the controller applies (not validated again on the way)."""
    from uwmanip_control.core import params, sliding_mode
    ctrl = harness.add(ControllerNode)
    client = AsyncParameterClient(harness.node('probe'), 'controller')
    calls = []
    real = params.validate

    def counting(spec, value, n_joints):
        if spec.name == 'k1':
            calls.append(value)
        return real(spec, value, n_joints)
    monkeypatch.setattr(params, 'validate', counting)
    monkeypatch.setattr(sliding_mode, 'validate', counting)
    (r,) = set_params(harness, client, [Parameter('k1', value=[2.5, 1.5])])
    assert r.successful and ctrl.core.config.k1 == (2.5, 1.5)
    assert calls == [[2.5, 1.5]]


def test_law_is_switched_at_runtime(harness):
    ctrl = harness.add(ControllerNode)
    client = AsyncParameterClient(harness.node('probe'), 'controller')
    (r,) = set_params(harness, client, [Parameter('law', value='tde_smc')])
    assert r.successful and ctrl.core.config.law is Law.TDE_SMC


def test_read_only_parameters_are_refused(harness):
    harness.add(MockHardwareNode, {'mode': 'lockstep'})
    client = AsyncParameterClient(harness.node('probe'), 'mock_hardware')
    for name, value in (('mode', 'realtime'), ('baud', 115200), ('serial_port', '/tmp/x')):
        (r,) = set_params(harness, client, [Parameter(name, value=value)])
        assert not r.successful and 'read-only' in r.reason


@pytest.mark.parametrize('node_cls,yaml_name', [(ControllerNode, 'controller.yaml'),
                                                (TrajectoryNode, 'trajectory.yaml'),
                                                (MockHardwareNode, 'mock_hardware.yaml')])
def test_config_params_files_load(harness, node_cls, yaml_name, tmp_path):
    import yaml
    path = os.path.join(CONFIG, yaml_name)
    with open(path) as f:
        doc = yaml.safe_load(f)
    (params,) = [v['ros__parameters'] for v in doc.values()]
    # Change one value so the file, not the defaults, is seen.
    key = {'controller.yaml': 'k1', 'trajectory.yaml': 'rate_hz',
           'mock_hardware.yaml': 'wave_height'}[yaml_name]
    params[key] = 0.25
    custom = tmp_path / yaml_name
    custom.write_text(yaml.safe_dump(doc))
    node = node_cls(context=harness.context, cli_args=['--ros-args', '--params-file',
                                                       str(custom)])
    harness.nodes.append(node)
    for name, value in params.items():
        got = node.get_parameter(name).value
        got = list(got) if not isinstance(got, (str, bool, int, float)) else got
        assert got == pytest.approx(value) if isinstance(value, float) else got == value


def test_bad_yaml_values_and_unknown_keys_refuse_to_start(harness, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/controller:\n  ros__parameters:\n    delta: 2.0\n')
    with pytest.raises(ParameterError, match=r'delta\[0\]=2.0 is invalid'):
        ControllerNode(context=harness.context, cli_args=['--ros-args', '--params-file',
                                                          str(bad)])
    typo = tmp_path / 'typo.yaml'
    typo.write_text('/**/controller:\n  ros__parameters:\n    k_1: 2.0\n')
    with pytest.raises(ValueError, match='unknown parameter.*k_1'):
        ControllerNode(context=harness.context, cli_args=['--ros-args', '--params-file',
                                                          str(typo)])
    # A value of the wrong type: the type, and the rule when there is more to it.
    with pytest.raises(ParameterError) as err:
        TrajectoryNode(context=harness.context, cli_args=['--ros-args', '-p', 'profile:=3'])
    assert str(err.value) == ("profile=3 is invalid: must be string, one of sine, setpoint, "
                              'hold, trajectory, jog')
    from uwmanip_driver.serial_driver_node import SerialDriverNode
    with pytest.raises(ParameterError) as err:
        SerialDriverNode(context=harness.context, cli_args=['--ros-args', '-p', 'port:=3'])
    assert str(err.value) == 'port=3 is invalid: must be string'


def test_descriptors_state_units_and_ranges(harness):
    ctrl = harness.add(ControllerNode)
    d = ctrl.describe_parameter('c')
    assert '[1/s]' in d.description and d.dynamic_typing
    assert d.additional_constraints == 'per joint, each in (0, inf)'
    assert ctrl.describe_parameter('delay_samples').integer_range[0].from_value == 1
    fb = ctrl.describe_parameter('feedback_timeout').floating_point_range[0]
    assert (fb.from_value, fb.to_value) == (0.001, 10.0)


def test_trajectory_start_time_is_fixed_at_start(harness):
    harness.add(TrajectoryNode, {'start_time': 5.0})
    client = AsyncParameterClient(harness.node('probe'), 'trajectory')
    (r,) = set_params(harness, client, [Parameter('start_time', value=10.0)])
    assert not r.successful and 'read-only' in r.reason


def test_the_trajectory_publishes_only_inside_the_arm_sides_limits(harness):
    """The driver publishes its limits (servo_modes, latched): a trajectory whose
    position_limits are not inside them publishes nothing and says so; a change that would
    leave them is refused with the reason; limits inside resume the stream."""
    from trajectory_msgs.msg import JointTrajectory

    from uwmanip_control.ros import servo_modes
    from uwmanip_control.ros.qos import QOS
    traj = harness.add(TrajectoryNode, {'amplitude': [0.3, 0.1], 'offset': [0.0, 0.0]})
    probe = harness.node('probe')
    got = []
    probe.create_subscription(JointTrajectory, 'reference', got.append, QOS)
    assert harness.spin_until(lambda: len(got) > 5, 5.0)
    arm = servo_modes.ServoModesPublisher(probe, 'board')
    arm.update(['joint1', 'joint2'], ['HOLD', 'HOLD'], False, 'not enabled', now=0.0,
               limits=[(-0.5, 1.6), (-2.4, 2.4)])  # (the setpoint target, 1.571 rad, inside)
    assert harness.spin_until(lambda: traj.supervisor.limits_refusal != '', 5.0)
    assert "joint1 [-1.75, 1.75] are not inside the arm side's [-0.5, 1.6]" in \
        traj.supervisor.limits_refusal
    harness.spin_for(0.1)
    n = len(got)
    harness.spin_for(0.3)
    assert len(got) == n  # nothing published
    client = AsyncParameterClient(probe, 'trajectory')
    (r,) = set_params(harness, client, [Parameter('position_limits',
                                                  value=[-0.6, 1.58, -2.0, 2.0])])
    assert not r.successful and "not inside the arm side's [-0.5, 1.6]" in r.reason
    (r,) = set_params(harness, client, [Parameter('position_limits',
                                                  value=[-0.45, 1.58, -2.0, 2.0])])
    assert r.successful and traj.supervisor.limits_refusal == ''
    assert harness.spin_until(lambda: len(got) > n + 5, 5.0)  # the stream goes on


@pytest.mark.parametrize('node_cls,name,change', [
    (ControllerNode, 'controller', Parameter('law', value='tde_smc')),
    (TrajectoryNode, 'trajectory', Parameter('profile', value='hold')),
    (MockHardwareNode, 'mock_hardware', Parameter('waves_enabled', value=False)),
])
def test_every_value_is_latched_on_the_parameters_topic(harness, node_cls, name, change):
    """~/parameters: every current value, for a late subscriber, and again after a change."""
    node = harness.add(node_cls, {'mode': 'lockstep'} if name == 'mock_hardware' else {})
    harness.spin_for(0.2)
    events = []
    late = harness.node('late_recorder')
    late.create_subscription(ParameterEvent, f'/{name}/parameters', events.append,
                             PARAMETERS_QOS)
    assert harness.spin_until(lambda: len(events) >= 1, 5.0)
    first = {p.name: parameter_value_to_python(p.value) for p in events[0].new_parameters}
    declared = set(node.list_parameters([], 0).names)
    assert set(first) == declared and events[0].node == f'/{name}'
    assert 'use_sim_time' in first
    client = AsyncParameterClient(late, name)
    (r,) = set_params(harness, client, [change])
    assert r.successful
    assert harness.spin_until(lambda: len(events) >= 2, 5.0)
    last = {p.name: parameter_value_to_python(p.value) for p in events[-1].new_parameters}
    assert last[change.name] == change.value
    assert {k: v for k, v in last.items() if k != change.name} == \
        {k: v for k, v in first.items() if k != change.name}
    (r,) = set_params(harness, client, [Parameter(change.name, value=1e9)])  # refused
    assert not r.successful
    harness.spin_for(0.2)
    assert len(events) == 2


@pytest.mark.parametrize('node_cls,name,value,reason', [
    (ControllerNode, 'position_limits', [1.0, 0.0, -2.0, 2.0], 'lower < upper'),
    (ControllerNode, 'position_limits', [-1.0, 1.0], '4 numbers'),
    (ControllerNode, 'soft_limit_k_position', 0.0, 'in (0, 1000]'),
    (ControllerNode, 'soft_limit_k_velocity', -1.0, 'out of range'),
    (TrajectoryNode, 'target', [2.0, 0.0], 'inside position_limits'),
    (TrajectoryNode, 'offset', [1.5, 0.0], 'a sine inside position_limits'),
    (TrajectoryNode, 'position_limits', [-1.0, 1.0, 0.0, 0.0], 'lower < upper'),
    (MockHardwareNode, 'estop_action', 'stop', 'one of hold, disable'),
    (MockHardwareNode, 'sway_frequency', 0.0, 'in (0, 20]'),
    (MockHardwareNode, 'sway_amplitude', -0.01, 'out of range'),
])
def test_the_wet_run_parameters_refuse_bad_values_with_a_reason(harness, node_cls, name, value,
                                                                reason):
    node = harness.add(node_cls, {'mode': 'lockstep'} if node_cls is MockHardwareNode else {})
    client = AsyncParameterClient(harness.node('probe'), node.get_name())
    (r,) = set_params(harness, client, [Parameter(name, value=value)])
    assert not r.successful and reason in r.reason, r.reason


def test_the_mock_arm_takes_the_vehicle_sway_at_runtime(harness):
    """ros2 param set mock_hardware sway_amplitude 0.02: the arm's base sways from then on."""
    node = harness.add(MockHardwareNode, {'mode': 'lockstep'})
    assert node.arm.settings.sway is None  # the default: a fixed base
    client = AsyncParameterClient(harness.node('probe'), 'mock_hardware')
    results = set_params(harness, client, [Parameter('sway_amplitude', value=0.02),
                                           Parameter('sway_frequency', value=1.25)])
    assert all(r.successful for r in results), [r.reason for r in results]
    with node.lock:
        sway = node.arm.arm.sway
        assert sway is not None and sway.params.amplitude == 0.02
        assert sway.params.period == pytest.approx(0.8, abs=1e-15)
        assert node.arm.arm.flow(0.1)[1] == pytest.approx(
            -0.02 * (2 * math.pi * 1.25) ** 2 * math.sin(2 * math.pi * 1.25 * 0.1), rel=1e-12)
    (r,) = set_params(harness, client, [Parameter('sway_amplitude', value=0.0)])
    assert r.successful
    assert node.arm.arm.sway is None


@pytest.mark.parametrize('name,value,reason', [
    ('directions', [1, 2], '+1 or -1 each'), ('gripper_direction', 0, '+1 or -1 each'),
    ('position_offsets', [0.0], '2 values'), ('velocity_limits', [7.0, 6.0], 'in (0, 6.07'),
    ('position_limits', [0.0, -1.0, -2.0, 2.0], 'lower < upper'),
    ('estop_action', 'brake', 'one of hold, disable'),
])
def test_the_driver_refuses_bad_calibration_and_limits_at_runtime(harness, name, value, reason):
    from uwmanip_driver.serial_driver_node import SerialDriverNode
    harness.add(SerialDriverNode, {'port': '/nonexistent/uwmanip_test_port'})
    client = AsyncParameterClient(harness.node('probe'), 'serial_driver')
    (r,) = set_params(harness, client, [Parameter(name, value=value)])
    assert not r.successful and reason in r.reason, r.reason
