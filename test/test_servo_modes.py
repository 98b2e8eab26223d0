"""``servo_modes`` as the arm side says it: on a change, and repeated; read back by parse."""

from uwmanip_control.ros import servo_modes

JOINTS = ['joint1', 'joint2']
HOLD = ['HOLD', 'HOLD']


class RecordingNode:
    """Stands in for a node: its one publisher keeps what it was given."""

    def __init__(self) -> None:
        self.sent = []

    def create_publisher(self, msg_type, topic, qos):
        assert topic == servo_modes.TOPIC and qos is servo_modes.QOS
        node = self

        class Publisher:
            def publish(self, msg) -> None:
                node.sent.append(msg)
        return Publisher()


def test_the_word_goes_out_on_a_change_and_again_every_repeat_period_unchanged():
    node = RecordingNode()
    pub = servo_modes.ServoModesPublisher(node, '/dev/serial/by-id/arm')
    t = 50.0
    assert not pub.repeat(t)  # nothing said yet: nothing to repeat
    assert pub.update(JOINTS, HOLD, False, 'not enabled', now=t)
    # 53 Hz of STATE with nothing new: quiet until the repeat period has passed.
    for k in range(1, 6):  # 5 / 53 s < REPEAT_S
        assert not pub.update(JOINTS, HOLD, False, 'not enabled', now=t + k / 53.0)
        assert not pub.repeat(t + k / 53.0)
    assert pub.repeat(t + servo_modes.REPEAT_S)
    assert not pub.repeat(t + servo_modes.REPEAT_S + 0.01)
    assert pub.update(JOINTS, ['TORQUE', 'TORQUE'], True, '',
                      now=t + servo_modes.REPEAT_S + 0.02)
    assert len(node.sent) == 3
    assert node.sent[1] is node.sent[0]  # the same word again
    arm = servo_modes.parse(node.sent[-1])
    assert arm.modes == {'joint1': 'TORQUE', 'joint2': 'TORQUE'} and arm.accepting
    assert arm.hardware_id == '/dev/serial/by-id/arm'
    held = servo_modes.parse(node.sent[0])
    assert not held.accepting and held.why == 'not enabled'
