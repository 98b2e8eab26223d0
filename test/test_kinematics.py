"""Forward and inverse kinematics of the arm: inverses of each other, and the URDF's own."""

import math
import xml.etree.ElementTree as ET

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from uwmanip_control.core import kinematics as k
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.params_file import config_path

ARM = description()
L1, L2 = k.lengths()
LIMITS = [(j.lower, j.upper) for j in ARM.joints]
angles = st.floats(-math.pi + 1e-3, math.pi - 1e-3)


def _rotation(axis, angle):
    """Rodrigues: the rotation matrix about a unit axis by an angle [rad]."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def _rpy(r, p, y):
    return _rotation((0, 0, 1), y) @ _rotation((0, 1, 0), p) @ _rotation((1, 0, 0), r)


def urdf_tool(q):
    """The gripper joint's origin in arm_base_link, composed from the URDF's joint transforms."""
    root = ET.parse(config_path('uwmanip.urdf')).getroot()
    joints = {j.get('name'): j for j in root.findall('joint')}
    T = np.eye(4)
    for name, angle in (('joint1', q[0]), ('joint2', q[1]), ('gripper_joint', 0.0)):
        j = joints[name]
        origin = j.find('origin')
        step = np.eye(4)
        step[:3, :3] = _rpy(*map(float, origin.get('rpy').split()))
        step[:3, 3] = [float(x) for x in origin.get('xyz').split()]
        turn = np.eye(4)
        turn[:3, :3] = _rotation([float(x) for x in j.find('axis').get('xyz').split()], angle)
        T = T @ step @ turn
    return T


def test_the_lengths_are_the_urdfs():
    assert (L1, L2) == (0.3, 0.2405)


@settings(max_examples=200, deadline=None)
@given(q1=angles, q2=angles)
def test_forward_is_the_urdfs_transform_chain(q1, q2):
    T = urdf_tool((q1, q2))
    tool = k.forward((q1, q2))
    assert T[0, 3] == pytest.approx(tool.x, abs=1e-12)
    assert T[1, 3] == pytest.approx(0.0, abs=1e-12)  # the arm's plane: y = 0
    assert T[2, 3] == pytest.approx(tool.z, abs=1e-12)
    # The pitch: the tool frame is arm_base_link's turned by q1 + q2 about -y.
    assert np.allclose(T[:3, :3], _rotation((0, -1, 0), tool.pitch), atol=1e-12)
    x, y, z, w = k.quaternion(tool.pitch)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(R, T[:3, :3], atol=1e-12)


def test_the_conventions_of_the_plant():
    assert k.forward((0.0, 0.0)) == pytest.approx((0.0, -(L1 + L2), 0.0))  # hanging down
    assert k.forward((math.pi / 2, 0.0)) == pytest.approx((L1 + L2, 0.0, math.pi / 2))
    # (pi/2, pi/2): link 1 level, link 2 straight up.
    assert k.forward((math.pi / 2, math.pi / 2))[:2] == pytest.approx((L1, L2))


@settings(max_examples=300, deadline=None)
@given(q1=angles, q2=st.floats(0.01, math.pi - 0.01), sign=st.sampled_from([1.0, -1.0]))
def test_inverse_undoes_forward_on_its_elbow(q1, q2, sign):
    q = (q1, sign * q2)
    tool = k.forward(q)
    elbow = k.Elbow.POSITIVE if sign > 0 else k.Elbow.NEGATIVE
    got = k.inverse(tool.x, tool.z, elbow)
    assert got == pytest.approx(q, abs=1e-7)
    assert k.inverse(tool.x, tool.z, k.Elbow.NEAREST, near=q) == pytest.approx(q, abs=1e-7)


@settings(max_examples=300, deadline=None)
@given(r=st.floats(abs(0.3 - 0.2405) + 1e-6, 0.3 + 0.2405 - 1e-6),
       angle=st.floats(-math.pi, math.pi), elbow=st.sampled_from([k.Elbow.POSITIVE,
                                                                  k.Elbow.NEGATIVE]))
def test_forward_undoes_inverse_over_the_workspace(r, angle, elbow):
    x, z = r * math.sin(angle), -r * math.cos(angle)
    q = k.inverse(x, z, elbow)
    tool = k.forward(q)
    assert (tool.x, tool.z) == pytest.approx((x, z), abs=1e-9)
    assert (q[1] >= 0.0) == (elbow is k.Elbow.POSITIVE)


def test_a_point_out_of_reach_or_beyond_the_limits_is_refused_with_why():
    with pytest.raises(k.Unreachable, match='out of reach'):
        k.inverse(0.6, 0.0)  # beyond l1 + l2 = 0.5405 m
    with pytest.raises(k.Unreachable, match='out of reach'):
        k.inverse(0.01, -0.02)  # inside |l1 - l2|
    with pytest.raises(k.Unreachable, match='not finite'):
        k.inverse(math.nan, 0.0)
    # Straight up over the shoulder: joint 1 would need pi, beyond its 1.9 rad.
    with pytest.raises(k.Unreachable, match='joint1 at 3.14.*outside its limits'):
        k.inverse(0.0, L1 + L2 - 1e-9, k.Elbow.POSITIVE, limits=LIMITS)
    with pytest.raises(ValueError, match='needs the current joint angles'):
        k.inverse(0.3, -0.3)  # nearest, but nearest to what


def test_the_nearest_elbow_is_the_one_nearer_the_arm():
    tool = k.forward((0.4, 0.9))
    assert k.inverse(tool.x, tool.z, near=(0.3, 0.8))[1] > 0.0
    other = k.inverse(tool.x, tool.z, k.Elbow.NEGATIVE)
    assert k.inverse(tool.x, tool.z, near=other) == pytest.approx(other)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.7, 1.7), st.floats(-2.2, 2.2).filter(lambda q2: abs(math.sin(q2)) > 0.05),
       st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))
def test_the_jacobian_is_the_derivative_and_joint_velocity_its_inverse(q1, q2, vx, vz):
    h = 1e-6
    jac = k.jacobian((q1, q2))
    for col, dq in enumerate(((h, 0.0), (0.0, h))):
        up = k.forward((q1 + dq[0], q2 + dq[1]))
        down = k.forward((q1 - dq[0], q2 - dq[1]))
        assert jac[0][col] == pytest.approx((up.x - down.x) / (2 * h), abs=1e-6)
        assert jac[1][col] == pytest.approx((up.z - down.z) / (2 * h), abs=1e-6)
    qd = k.joint_velocity((q1, q2), vx, vz)
    assert jac[0][0] * qd[0] + jac[0][1] * qd[1] == pytest.approx(vx, abs=1e-9)
    assert jac[1][0] * qd[0] + jac[1][1] * qd[1] == pytest.approx(vz, abs=1e-9)


def test_no_joint_velocity_moves_the_tool_at_the_stretched_pose():
    with pytest.raises(ValueError, match='singular'):
        k.joint_velocity((0.3, 0.0), 0.01, 0.0)
