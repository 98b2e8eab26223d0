"""The trajectory node's ``~/tool_pose``: the gripper's pose from joint_states."""

import math

from geometry_msgs.msg import PoseStamped
import pytest

from ros_harness import FakeArm
from uwmanip_control.core import kinematics
from uwmanip_control.ros.qos import QOS
from uwmanip_control.trajectory_node import TrajectoryNode


def test_the_tool_pose_follows_the_joint_states_at_most_at_the_nodes_rate(harness):
    harness.add(TrajectoryNode, {'rate_hz': 20.0})
    arm = FakeArm(harness, q=(0.4, 0.9))
    got = []
    arm.node.create_subscription(PoseStamped, '/trajectory/tool_pose', got.append, QOS)
    # Named elbow first: the URDF's joints are matched by name, not by position.
    for _ in range(200):  # 1 kHz for 0.2 s of the test's spinning
        arm.state(names=('joint2', 'joint1'), q=(0.9, 0.4))
        harness.spin_for(0.001)
    assert harness.spin_until(lambda: len(got) >= 2, 5.0)
    tool = kinematics.forward((0.4, 0.9))
    msg = got[-1]
    assert msg.header.frame_id == 'arm_base_link'
    p, o = msg.pose.position, msg.pose.orientation
    assert (p.x, p.y, p.z) == pytest.approx((tool.x, 0.0, tool.z), abs=1e-12)
    assert (o.x, o.y, o.z, o.w) == pytest.approx(kinematics.quaternion(1.3), abs=1e-12)
    assert math.hypot(p.x, p.z) < 0.3 + 0.2405
    # At most rate_hz: the samples were 1 ms apart, the poses at least 50 ms.
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
    assert all(b - a >= 0.045 for a, b in zip(stamps, stamps[1:])), stamps
    # A message of other joints (the gripper's own) gives no pose.
    n = len(got)
    arm.state(names=('gripper_joint',), q=(0.5,), qd=(0.0,), dt=1.0)
    harness.spin_for(0.2)
    assert len(got) == n
