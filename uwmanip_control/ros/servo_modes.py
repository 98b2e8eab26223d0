"""``servo_modes``: whether each joint's torque acts, as the arm's side reports it.

Published by the arm's side (serial_driver from every STATE, mock_hardware in topic mode)
as diagnostic_msgs/DiagnosticStatus on ``servo_modes`` (relative, so it follows the
namespace), reliable, transient local, keep last 1, whenever it changes and at least every
``REPEAT_S`` while the arm side's state flows (a controller that lost joint_states takes
the arm side's word again only from a message that came after the loss):

* ``values``: one KeyValue per joint, key = the joint's name, value = its servo's mode as
  the board reports it: ``TORQUE``, ``HOLD`` (a command acts on both: it returns a holding
  servo to torque mode), ``DISABLED`` or ``FAULT``; and ``accepting_commands`` = ``true``
  or ``false``: whether the arm's side sends a command on to the servos now (the driver
  does not while no VERSION came, an e-stop is latched, or the arm was not enabled on this
  link); and ``position_limits`` = ``[lower1, upper1, ...]`` [rad] in the order of the
  joints above, the arm side's own (the controller's must lie inside them), when it has
  them;
* ``level``: OK while commands act on every joint, WARN otherwise; ``message`` says why;
  ``hardware_id`` names the device.

The controller commands only while ``accepting_commands`` is true and every joint is in
TORQUE or HOLD (``require_arm_state``); ``ros2 topic echo servo_modes`` shows it.
"""

import math
import time
from typing import Callable, Dict, NamedTuple, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node

from uwmanip_control.core.hardware import COMMAND_ACTS_NAMES
from uwmanip_control.ros.qos import REFERENCE_QOS

TOPIC = 'servo_modes'
QOS = REFERENCE_QOS  # latched: a controller that starts late learns the modes at once
ACCEPTING = 'accepting_commands'
LIMITS = 'position_limits'
NOT_JOINTS = (ACCEPTING, LIMITS)
# [s] the arm side says its word again at least this often, unchanged or not: the driver's
# default command_timeout, so that after a stall of the controller's host the wait for the
# word adds little to the hold (with 0.5 s the whole-chain test of test_serial_nodes lost
# effort in its samples under load in 3 runs of 3).
REPEAT_S = 0.1


def message(joints: Sequence[str], modes: Sequence[str], accepting: bool, why: str,
            hardware_id: str, limits: Optional[Sequence[Tuple[float, float]]] = None
            ) -> DiagnosticStatus:
    """Build the ``servo_modes`` message for ``modes`` (ServoMode names), ``joints`` order."""
    ok = accepting and all(m in COMMAND_ACTS_NAMES for m in modes)
    values = [KeyValue(key=j, value=m) for j, m in zip(joints, modes)]
    values.append(KeyValue(key=ACCEPTING, value='true' if accepting else 'false'))
    if limits is not None:
        flat = [float(x) for pair in limits for x in pair]
        values.append(KeyValue(key=LIMITS, value=repr(flat)))
    return DiagnosticStatus(level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN,
                            name='servo modes', message='commands act' if ok else why,
                            hardware_id=hardware_id, values=values)


class ArmState(NamedTuple):
    """What ``servo_modes`` says: modes by joint, whether commands act, why not, limits.

    ``hardware_id``: the device that says it (the serial port's by-id path, or the mock's
    name).
    """

    modes: Dict[str, str]
    accepting: bool
    why: str
    limits: Optional[Dict[str, Tuple[float, float]]]  # joint -> (lower, upper) [rad]
    hardware_id: str = ''


def parse(msg: DiagnosticStatus) -> ArmState:
    """Return the ArmState a ``servo_modes`` message carries."""
    modes = {kv.key: kv.value for kv in msg.values if kv.key not in NOT_JOINTS}
    accepting = any(kv.key == ACCEPTING and kv.value == 'true' for kv in msg.values)
    limits = None
    flat = next((kv.value for kv in msg.values if kv.key == LIMITS), None)
    if flat is not None:
        try:
            x = [float(v) for v in flat.strip('[]').split(',')]
        except ValueError:
            x = []
        if len(x) == 2 * len(modes):
            limits = {j: (x[2 * i], x[2 * i + 1]) for i, j in enumerate(modes)}
    return ArmState(modes, accepting, '' if accepting else msg.message, limits,
                    msg.hardware_id)


class ServoModesPublisher:
    """Publishes ``servo_modes``: on a change (``update``), and again after REPEAT_S.

    ``repeat`` says the last state again when REPEAT_S passed without a message.
    """

    def __init__(self, node: Node, hardware_id: str) -> None:
        self.hardware_id = hardware_id
        self._pub = node.create_publisher(DiagnosticStatus, TOPIC, QOS)
        self._last: Optional[tuple] = None
        self._msg: Optional[DiagnosticStatus] = None
        self._sent_at = -math.inf  # [s] steady time of the last message

    def update(self, joints: Sequence[str], modes: Sequence[str], accepting: bool,
               why: str, *, now: float,
               limits: Optional[Sequence[Tuple[float, float]]] = None) -> bool:
        """Say the arm side's state at steady time ``now`` [s] if it changed; True if sent."""
        key = (tuple(joints), tuple(modes), bool(accepting), why,
               None if limits is None else tuple(map(tuple, limits)))
        if key == self._last:
            return False
        self._last = key
        self._msg = message(joints, modes, accepting, why, self.hardware_id, limits)
        self._send(now)
        return True

    def repeat(self, now: float) -> bool:
        """Say the last state again if REPEAT_S [s] passed since a message; True if sent.

        The driver calls it after the samples of a read, so the repeat costs them no latency.
        """
        if self._msg is None or now - self._sent_at < REPEAT_S:
            return False
        self._send(now)
        return True

    def _send(self, now: float) -> None:
        self._sent_at = now
        self._pub.publish(self._msg)


def arm_hardware_id(state: Optional[ArmState]) -> str:
    """Name the device a controlling node drives, for its diagnostics' ``hardware_id``."""
    if state is None or not state.hardware_id:
        return 'no arm side yet (servo_modes)'
    return state.hardware_id


def subscribe(node: Node, callback: Callable[[ArmState], None]) -> None:
    """Call ``callback(state)`` with the ArmState of every ``servo_modes`` message."""
    node.create_subscription(DiagnosticStatus, TOPIC, lambda m: callback(parse(m)), QOS)


def announce_ready_arm(node: Node, joints: Sequence[str], hardware_id: str) -> list:
    """Publish, latched, what an arm side says when commands act: no e-stop, torque mode.

    For a node that stands in for the arm's side (a benchmark's or a test's fake arm): it
    says on ``emergency_stop/active`` that no stop is latched and on ``servo_modes`` that
    every joint is in torque mode and commands are taken.  Returns the e-stop publisher and
    the ``ServoModesPublisher`` (keep them: the latched values live in them; call its
    ``repeat`` with the samples, as a live arm side does).
    """
    from std_msgs.msg import Bool

    from uwmanip_control.ros.estop import ACTIVE_TOPIC, ESTOP_QOS
    estop = node.create_publisher(Bool, ACTIVE_TOPIC, ESTOP_QOS)
    estop.publish(Bool(data=False))
    modes = ServoModesPublisher(node, hardware_id)
    modes.update(joints, ['TORQUE'] * len(joints), True, '', now=time.monotonic())
    return [estop, modes]
