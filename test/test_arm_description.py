"""The arm described once: the URDF, the plant's defaults and every node's limits agree."""

import math
import os
import xml.etree.ElementTree as ET

import pytest

from uwmanip_control.core import hardware
from uwmanip_control.core.arm_description import description, HARD_STOP_MARGIN, parse
from uwmanip_control.core.joint_limits import clamp_reference, SoftLimits
from uwmanip_control.core.params import defaults
from uwmanip_control.supervision import controller_params, trajectory_params
from uwmanip_driver.mock.mock_arm import HARD_STOPS, MockArm, MockSettings
from uwmanip_driver.mock.plant import ArmParameters
from uwmanip_driver.supervision import driver_params

URDF = os.path.join(os.path.dirname(__file__), '..', 'config', 'uwmanip.urdf')


def test_the_urdf_is_well_formed_with_a_chain_of_revolute_joints():
    root = ET.parse(URDF).getroot()
    assert root.tag == 'robot' and root.get('name') == 'uwmanip'
    links = {link.get('name') for link in root.findall('link')}
    for joint in root.findall('joint'):  # what check_urdf checks: parents and children exist
        assert joint.get('type') == 'revolute'
        assert joint.find('parent').get('link') in links
        assert joint.find('child').get('link') in links
        lim = joint.find('limit')
        assert float(lim.get('lower')) < float(lim.get('upper'))
    children = [j.find('child').get('link') for j in root.findall('joint')]
    assert sorted(links - set(children)) == ['arm_base_link']  # the arm's own root (REP-105)


def test_the_plant_defaults_are_the_urdf():
    arm, plant = description(), ArmParameters()
    assert plant.masses == (10.0, 7.0) == tuple(link.mass for link in arm.links)  # Table 2
    assert plant.joint_inertias == pytest.approx((0.336, 0.135), abs=1e-12)
    assert plant.lengths == (0.3, 0.2405) and plant.diameters == (0.127, 0.127)


def test_every_limit_defaults_from_the_urdf():
    arm = description()
    assert tuple(j.effort for j in arm.joints) == hardware.PEAK_TORQUE_NM
    assert all(j.velocity == pytest.approx(hardware.MAX_SPEED_RAD_S, abs=1e-4)
               for j in arm.joints)
    drv = defaults(driver_params.SPECS)
    assert drv['position_limits'] == arm.position_limits == [-1.9, 1.9, -2.4, 2.4]
    assert defaults(controller_params.SPECS)['position_limits'] == arm.soft_limits
    assert defaults(trajectory_params.SPECS)['position_limits'] == arm.soft_limits
    assert defaults(controller_params.SPECS)['soft_limit_k_position'] == \
        arm.joints[0].k_position
    assert [x for pair in HARD_STOPS for x in pair] == pytest.approx(
        [v + s * HARD_STOP_MARGIN for v, s in zip(arm.position_limits, (-1, 1, -1, 1))])


def test_a_urdf_missing_a_joint_is_refused():
    text = open(URDF).read().replace('name="joint2"', 'name="elbow"')
    with pytest.raises(ValueError, match='no joint joint2'):
        parse(text)


def test_the_soft_limit_band_cuts_outward_torque_and_brakes():
    band = SoftLimits(((-1.0, 1.0),), 10.0, 20.0, 6.0)
    (lo, hi), = band.effort_bounds([0.0], [0.0], [28.0])
    assert (lo, hi) == (-28.0, 28.0)  # far inside: nothing changes
    (lo, hi), = band.effort_bounds([1.0], [0.0], [28.0])
    assert hi == 0.0 and lo == -28.0  # at the limit: no outward torque
    (lo, hi), = band.effort_bounds([0.95], [1.0], [28.0])
    assert hi == pytest.approx(-20.0 * (1.0 - 0.5))  # moving out fast: a brake
    (lo, hi), = band.effort_bounds([1.05], [0.0], [28.0])
    assert hi < 0.0  # beyond: pushed back in
    (p, v, a), clamped = clamp_reference(([1.5], [0.3], [0.1]), [(-1.0, 1.0)])
    assert clamped and (p, v, a) == ([1.0], [0.0], [0.0])


def test_the_mock_arm_stops_at_its_mechanical_stop():
    arm = MockArm(MockSettings(waves=None, initial_positions=(1.5, 0.0)), 0.001)
    for k in range(3000):  # full torque outward for 3 s
        arm.command([28.0, 0.0], k * 0.001)
        arm.step(k * 0.001)
    hi = HARD_STOPS[0][1]
    assert arm.stop_contacts > 0 and hi < arm.state[0] < hi + 0.02  # 28 / 2000 N m/rad
    assert all(math.isfinite(x) for x in arm.state)
