"""The hot-path wait-set thread: delivers messages, and a callback bug stops the process."""

import pytest
import rclpy
from std_msgs.msg import Float64MultiArray

from ros_harness import Harness
from uwmanip_control.ros.hot_path import Backend, backend, HotPath, rclpy_version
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


@pytest.mark.parametrize('mode', ['waitset', 'executor', 'events'])
def test_every_backend_delivers_in_order_and_stops(harness, mode):
    owner = harness.node('owner')
    got = []
    hot = HotPath(owner, [(Float64MultiArray, 'y', lambda m: got.append(m.data[0]), QOS,
                           False)], mode=Backend(mode))
    pub = owner.create_publisher(Float64MultiArray, 'y', QOS)
    try:
        assert harness.spin_until(lambda: pub.get_subscription_count() == 1, 5.0)
        for i in range(50):
            pub.publish(Float64MultiArray(data=[float(i)]))
        assert harness.spin_until(lambda: len(got) == 50, 5.0)
        assert got == [float(i) for i in range(50)] and hot.alive
    finally:
        hot.close()
    assert not hot.alive


def test_a_bad_backend_name_is_refused_with_the_choices(monkeypatch):
    monkeypatch.setenv('UWMANIP_HOT_PATH', 'fastest')
    with pytest.raises(ValueError, match='waitset, executor, events'):
        backend()


def test_the_waitset_backend_refuses_an_unchecked_rclpy(monkeypatch):
    from uwmanip_control.ros import hot_path
    monkeypatch.setattr(hot_path, 'rclpy_version', lambda: '9.0.0')
    with pytest.raises(RuntimeError, match='UWMANIP_HOT_PATH=executor'):
        hot_path.waitset_api()
    assert rclpy_version().startswith('7.')
