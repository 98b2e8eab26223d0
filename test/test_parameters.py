"""One spec per parameter: the schema's rules, and its defaults equal everywhere they appear
(the spec, the shipped YAML, the core's own defaults)."""

import math
import os

from hypothesis import given, strategies as st
import pytest

from uwmanip_control.core.params import defaults, ParamSpec, validate, validate_all
from uwmanip_control.core.params_file import config_path, load_settings, node_values
from uwmanip_control.core.sliding_mode import ControllerConfig
from uwmanip_control.core.validation import ParameterError
from uwmanip_control.supervision import controller_params, trajectory_params
from uwmanip_driver.mock import mock_params
from uwmanip_driver.mock.mock_arm import MockSettings
from uwmanip_driver.mock.servo_hold import HoldGains
from uwmanip_driver.mock.waves import WaveParameters
from uwmanip_driver.supervision import driver_params

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
NODES = {'controller': controller_params, 'trajectory': trajectory_params,
         'mock_hardware': mock_params, 'serial_driver': driver_params}


@pytest.mark.parametrize('node', sorted(NODES))
def test_the_shipped_yaml_holds_exactly_the_spec_defaults(node):
    module = NODES[node]
    values = node_values(os.path.join(CONFIG, f'{node}.yaml'), node)
    assert set(values) == set(module.NAMES)
    canon = validate_all(module.SPECS, values)
    assert canon == validate_all(module.SPECS, defaults(module.SPECS))


@pytest.mark.parametrize('node', sorted(NODES))
def test_the_defaults_are_valid_and_build_settings(node):
    module = NODES[node]
    module.Settings(defaults(module.SPECS))


def test_the_controller_spec_defaults_are_the_cores():
    settings = controller_params.Settings(defaults(controller_params.SPECS))
    assert settings.config == ControllerConfig().validated()


def test_the_mock_spec_defaults_are_the_cores():
    arm = mock_params.Settings(defaults(mock_params.SPECS)).arm
    core = MockSettings()
    assert arm.initial_positions == core.initial_positions
    assert arm.torque_limits == core.torque_limits
    assert arm.uncertainty == core.uncertainty and arm.hold == HoldGains()
    assert arm.command_timeout == core.command_timeout
    w = WaveParameters()
    assert (arm.waves.hs, arm.waves.tp, arm.waves.depth, arm.waves.n_bands, arm.waves.seed,
            arm.waves.spectrum) == (w.hs, w.tp, w.depth, w.n_bands, w.seed, w.spectrum)


@pytest.mark.parametrize('name,value,fragment', [
    ('delta', 1.0, '(0, 1)'), ('delta', 0.0, '(0, 1)'), ('c', -1.0, '(0, inf)'),
    ('torque_limits', [28.0], 'exactly 2 numbers'), ('torque_limits', 1e9, '(0, 28]'),
    ('torque_limits', [28.0, 12.0], 'joint2 at most 11 N m'), ('mbar', [0.1, math.nan], 'finite'),
    ('law', 'pid', 'one of smc'), ('law', 1, 'a string'), ('delay_samples', 0, '[1, 1000]'),
    ('delay_samples', 1.5, 'an integer'), ('feedback_timeout', 0.0, '[0.001, 10]'),
    ('joints', ['a', 'a'], 'distinct'), ('inertia_bounds', [1.0, 0.5, 0.1, 0.2], 'min <= max'),
    ('publish_study_topics', 1, 'true or false'),
])
def test_a_bad_controller_value_is_refused_with_its_rule(name, value, fragment):
    values = defaults(controller_params.SPECS)
    values[name] = value
    with pytest.raises(ParameterError) as err:
        controller_params.Settings(values)
    assert name in str(err.value) and fragment in str(err.value)


def test_a_one_element_list_is_not_broadcast_but_a_number_is():
    spec = ParamSpec('g', 1.0, 'a gain', low=0.0, per_joint=True, low_open=True)
    assert validate(spec, 2.0, 2) == (2.0, 2.0)
    with pytest.raises(ParameterError, match='one per joint'):
        validate(spec, [2.0], 2)


def test_integers_are_taken_for_doubles_and_refused_for_strings():
    spec = ParamSpec('x', 1.0, 'a double', low=0.0, high=10.0)
    assert validate(spec, 3, 2) == 3.0 and isinstance(validate(spec, 3, 2), float)
    with pytest.raises(ParameterError):
        validate(ParamSpec('s', 'a', 'a string', choices=('a', 'b')), 3, 2)


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_an_open_range_holds_for_any_float(x):
    spec = ParamSpec('d', 0.5, 'in (0, 1)', low=0.0, high=1.0, low_open=True, high_open=True)
    if math.isfinite(x) and 0.0 < x < 1.0:
        assert validate(spec, x, 1) == x
    else:
        with pytest.raises(ParameterError):
            validate(spec, x, 1)


def test_the_offline_tools_load_a_params_file_as_the_node_does(tmp_path):
    path = tmp_path / 'gains.yaml'
    path.write_text('/**/controller:\n  ros__parameters:\n    k1: 4\n    check_latency: 0.02\n'
                    '    inertia_bounds: [1.0, 2.0, 0.1, 0.3]\n')
    s = load_settings(str(path), 'controller', controller_params.SPECS,
                      controller_params.Settings)
    assert s.config.k1 == (4.0, 4.0) and s.check_latency == 0.02
    assert s.inertia_bounds == [(1.0, 2.0), (0.1, 0.3)]
    path.write_text('/**/controller:\n  ros__parameters:\n    kk1: 4.0\n')
    with pytest.raises(ParameterError, match='unknown: kk1'):
        load_settings(str(path), 'controller', controller_params.SPECS,
                      controller_params.Settings)


def test_every_spec_has_units_or_is_dimensionless_and_a_meaning():
    for module in NODES.values():
        for spec in module.SPECS:
            assert spec.description and spec.rule, spec.name


def test_shipped_configs_are_found_with_nothing_sourced(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    path = config_path('serial_link.yaml')
    assert os.path.isfile(path) and path.endswith(os.path.join('config', 'serial_link.yaml'))
    with pytest.raises(FileNotFoundError, match='no_such.yaml'):
        config_path('no_such.yaml')
