"""Record topics into a rosbag2 from rclpy with the rosbags writer, as ``ros2 bag record`` does.

Raw CDR is written untouched.  Each topic's connection is added at its first message with
the QoS its publishers offer (read from the graph), so a replay re-creates latched topics
as latched.  Log times are the receive time, or, with ``sim_time``, the simulated time of
the latest ``/clock`` message, so ``ros2 bag play --clock`` replays at the simulated pace.
All subscriptions are served by one thread (``ros.hot_path``): an executor cannot keep up
with a dozen topics at 1 kHz.
"""

import time
from typing import Dict, Optional

from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from uwmanip_control.ros.hot_path import HotPath

LATCHED_SUFFIXES = ('/reference', '/parameters')  # topics the project publishes latched
LATCHED_EXCEPT = ('/controller/reference',)  # the law's reference is a plain stream
DEPTH = 1000  # [messages] the recorder's subscription queue


def message_class(msgtype: str):
    """Return the rclpy message class of 'pkg/msg/Name'."""
    pkg, _, name = msgtype.split('/')
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


def latched(topic: str) -> bool:
    return topic.endswith(LATCHED_SUFFIXES) and not topic.endswith(LATCHED_EXCEPT)


def _qos_time(d):
    from rosbags.interfaces import QosTime
    ns = d.nanoseconds
    if ns >= 2 ** 63 - 1 or ns < 0:  # infinite: rosbag2 writes the maximum
        return QosTime(sec=2147483647, nsec=4294967295)
    return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def offered_qos(profile: QoSProfile):
    """Return the rosbags Qos of an rclpy QoSProfile (for the bag's metadata)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability)
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=_qos_time(profile.deadline), lifespan=_qos_time(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class BagRecorder:
    """Writes the raw messages of ``topics`` ({name: 'pkg/msg/Type'}) into a rosbag2 at path.

    ``storage``: 'mcap' or 'sqlite3'.  ``counts`` holds the messages written per topic and
    ``sim_time`` [s] the latest /clock (with ``sim_time`` the log time of every message).
    """

    def __init__(self, node: Node, path: str, topics: Dict[str, str],
                 storage: str = 'mcap', sim_time: bool = False) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
        self._node = node
        self._store = get_typestore(Stores.ROS2_JAZZY)
        self._types = dict(topics)
        if sim_time and '/clock' not in self._types:
            self._types['/clock'] = 'rosgraph_msgs/msg/Clock'
        self._use_sim = sim_time
        self.path = path
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.writer.open()
        self._conns: Dict[str, object] = {}
        self.counts: Dict[str, int] = {}
        self.sim_time = 0.0
        self._sim_ns = 0
        subs = []
        for topic, msgtype in self._types.items():
            qos = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched(topic)
                             else DurabilityPolicy.VOLATILE)
            subs.append((message_class(msgtype), topic,
                         lambda raw, tp=topic: self._on(tp, raw), qos, True))
        self._hot: Optional[HotPath] = HotPath(node, subs, suffix='bag')

    def _connection(self, topic: str):
        conn = self._conns.get(topic)
        if conn is None:
            infos = self._node.get_publishers_info_by_topic(topic)
            profiles = [offered_qos(i.qos_profile) for i in infos[:1]]
            if not profiles:  # the publisher already left: say what a recorder expects
                profiles = [offered_qos(QoSProfile(
                    depth=1 if latched(topic) else 100,
                    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL if latched(topic)
                    else DurabilityPolicy.VOLATILE, liveliness=LivelinessPolicy.AUTOMATIC))]
            conn = self.writer.add_connection(topic, self._types[topic], typestore=self._store,
                                              offered_qos_profiles=profiles)
            self._conns[topic] = conn
        return conn

    def _on(self, topic: str, raw: bytes) -> None:
        if topic == '/clock':
            c = deserialize_message(raw, Clock).clock
            self._sim_ns = max(self._sim_ns, c.sec * 1_000_000_000 + c.nanosec)
            self.sim_time = self._sim_ns * 1e-9
        stamp = self._sim_ns if self._use_sim else time.time_ns()
        self.writer.write(self._connection(topic), stamp, raw)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        """Stop the subscriptions and close the bag (readable afterwards)."""
        if self._hot is not None:
            self._hot.close()
            self._hot = None
            self.writer.close()
