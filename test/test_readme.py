"""The README stays true to the code: every parameter, executable and config is documented."""

import os

import pytest

from uwmanip_control import controller_node, trajectory_node
from uwmanip_control.core.params import markdown_table
from uwmanip_driver import serial_driver_node
from uwmanip_driver.mock import mock_hardware_node

ROOT = os.path.join(os.path.dirname(__file__), '..')
README = open(os.path.join(ROOT, 'README.md')).read()


NODE_SECTIONS = pytest.mark.parametrize('module,section', [
    (controller_node, '### controller'), (trajectory_node, '### trajectory'),
    (mock_hardware_node, '### mock_hardware'), (serial_driver_node, '### serial_driver')])


def _section(head: str) -> str:
    """Return the README text from ``head`` to the next third-level heading."""
    start = README.index(head)
    end = README.find('\n### ', start + 1)
    return README[start:end if end > 0 else None]


@NODE_SECTIONS
def test_every_parameter_is_documented_in_its_section(module, section):
    text = _section(section)
    for spec in module.SPECS:
        assert f'| `{spec.name}` |' in text, spec.name
        assert ('read-only' in text.split(f'| `{spec.name}` |')[1].split('\n')[0]) == \
            spec.read_only, spec.name


@NODE_SECTIONS
def test_each_parameter_table_is_the_one_the_specs_make(module, section):
    assert markdown_table(module.SPECS) in _section(section), (
        f'the {section} table differs from the specs: regenerate it with '
        'uwmanip_control.core.params.markdown_table')


def test_the_two_commands_lead_and_ci_calls_the_test_command():
    head = README[:600]
    assert 'bash .ci/demo' in head and 'bash .ci/test' in head
    ci = open(os.path.join(ROOT, '.ci', 'run')).read()
    assert 'bash .ci/test' in ci and 'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in ci
    assert 'ROS_DOMAIN_ID' in ci


def test_every_config_file_is_mentioned():
    for name in os.listdir(os.path.join(ROOT, 'config')):
        assert name in README, name
