"""The hot-path wait-set thread: delivers messages, and a callback bug stops the process."""

import rclpy
from std_msgs.msg import Float64MultiArray

from ros_harness import Harness
from uwmanip_control.ros.hot_path import HotPath
from uwmanip_control.ros.qos import QOS


def test_hot_path_delivers_and_a_failing_callback_shuts_the_context_down(domain_id):
    h = Harness(domain_id)
    owner = h.node('owner')
    got = []

    def cb(msg):
        if msg.data[0] < 0:
            raise RuntimeError('bug in a callback')
        got.append(list(msg.data))
    hot = HotPath(owner, [(Float64MultiArray, 'x', cb, QOS, False)])
    pub = owner.create_publisher(Float64MultiArray, 'x', QOS)
    try:
        assert h.spin_until(lambda: pub.get_subscription_count() == 1, 5.0)
        pub.publish(Float64MultiArray(data=[1.0, 2.0]))
        assert h.spin_until(lambda: got == [[1.0, 2.0]], 5.0)
        pub.publish(Float64MultiArray(data=[-1.0]))
        assert hot.wait(5.0)  # the hot thread takes it, fails, shuts down and ends
        assert not hot.alive and not h.context.ok()
        assert 'bug in a callback' in hot.error
    finally:
        hot.close()
        if h.context.ok():
            h.close()
        else:
            for n in h.nodes:
                n.destroy_node()
            rclpy.try_shutdown(context=h.context)
