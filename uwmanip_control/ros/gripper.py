"""The gripper on ROS: its joint in ``joint_states`` and its move on ``gripper/status``.

One implementation for the serial driver and the mock arm:

* ``add_to(msg, position)`` appends ``gripper_joint`` (the URDF's name) to a JointState of
  the arm's joints: its position [rad]; its velocity and effort NaN, since the board does
  not report them (robot_state_publisher and RViz read the position; the controller reads
  only the joints it controls).
* ``StatusPublisher`` publishes ``gripper/status`` (diagnostic_msgs/DiagnosticStatus,
  latched) each time the move's state changes: values ``state`` (moving, arrived,
  stalled), ``target`` and ``position`` [rad]; level OK, or WARN when stalled.
"""

import math
from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState

from uwmanip_control.core.arm_description import GRIPPER_JOINT
from uwmanip_control.core.gripper import GripperMove, GripperWatch
from uwmanip_control.ros.qos import REFERENCE_QOS

TOPIC = 'gripper/status'
QOS = REFERENCE_QOS  # reliable, transient local, depth 1: a late subscriber gets the latest


def add_to(msg: JointState, position: Optional[float]) -> JointState:
    """Append the gripper's joint at ``position`` [rad] (nothing when it is not known)."""
    if position is None:
        return msg
    msg.name = list(msg.name) + [GRIPPER_JOINT]
    msg.position = list(msg.position) + [float(position)]
    if len(msg.velocity):
        msg.velocity = list(msg.velocity) + [math.nan]
    if len(msg.effort):
        msg.effort = list(msg.effort) + [math.nan]
    return msg


class StatusPublisher:
    """Publishes a GripperWatch's state on ``gripper/status`` when it changes."""

    def __init__(self, node: Node, hardware_id: str) -> None:
        self._pub = node.create_publisher(DiagnosticStatus, TOPIC, QOS)
        self.hardware_id = hardware_id
        self._said = (GripperMove.NONE, 0)  # (state, move) last published

    def update(self, watch: GripperWatch) -> None:
        """Publish ``watch``'s state if it changed, or a new move began, since last said."""
        key = (watch.state, watch.moves)
        if watch.state is GripperMove.NONE or key == self._said:
            return
        self._said = key
        level = DiagnosticStatus.WARN if watch.state is GripperMove.STALLED \
            else DiagnosticStatus.OK
        values = [KeyValue(key='state', value=watch.state.value),
                  KeyValue(key='target', value=f'{watch.target:.4f}')]
        if watch.position is not None:
            values.append(KeyValue(key='position', value=f'{watch.position:.4f}'))
        self._pub.publish(DiagnosticStatus(level=level, name='gripper', message=watch.text(),
                                           hardware_id=self.hardware_id, values=values))
