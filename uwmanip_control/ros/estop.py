"""The emergency stop over ROS: the demand topic, the arm side's latch, services and state.

Topics (relative, so they follow the namespace; both std_msgs/Bool, reliable, transient
local, keep last 1):

* ``emergency_stop``: the operator's demand; true stops everything at once;
* ``emergency_stop/active``: published by the arm's side (serial_driver, or mock_hardware in
  topic mode): true while its latched stop is in force.

The arm's side offers ``~/estop`` (std_srvs/Trigger: latch a stop) and ``~/release``
(std_srvs/Trigger: end it, refused while the demand is true).  The controller and the
trajectory follow both topics: stopped while either is true.
"""

from typing import Any, Callable, Dict, Optional, Tuple

from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from uwmanip_control.core.estop import EstopLatch
from uwmanip_control.ros.qos import PARAMETERS_QOS

ESTOP_QOS = PARAMETERS_QOS  # latched: a node that starts late learns a stop at once
DEMAND_TOPIC = 'emergency_stop'
ACTIVE_TOPIC = 'emergency_stop/active'


class ArmEstop:
    """The arm side: latch on demand or ``~/estop``, ``~/release``, publish the latch.

    ``engage()`` is called once per latched stop (make the arm safe), ``release()`` when it
    ends (the servos keep holding until commanded).  Callbacks run in the node's executor.
    """

    def __init__(self, node: Node, engage: Callable[[], None],
                 release: Callable[[], None]) -> None:
        self.latch = EstopLatch()
        self._node = node
        self._engage = engage
        self._release = release
        self._pub = node.create_publisher(Bool, ACTIVE_TOPIC, ESTOP_QOS)
        node.create_subscription(Bool, DEMAND_TOPIC, self._on_demand, ESTOP_QOS)
        node.create_service(Trigger, '~/estop', self._srv_estop)
        node.create_service(Trigger, '~/release', self._srv_release)
        self._publish()

    @property
    def active(self) -> bool:
        return self.latch.active

    def report(self, values: Dict[str, Any], level: str, message: str) -> Tuple[str, str]:
        """Add the stop to the diagnostics ``values``; the (level, message) in force."""
        values['emergency_stop'] = self.latch.active
        if self.latch.active:
            return 'error', f'emergency stop latched ({self.latch.reason})'
        return level, message

    def _publish(self) -> None:
        self._pub.publish(Bool(data=self.latch.active))

    def _engaged(self, event: Optional[str]) -> None:
        if event == 'engaged':
            self._engage()
            self._node.get_logger().error(f'EMERGENCY STOP ({self.latch.reason}): the arm '
                                          'holds; ~/release ends it once emergency_stop is '
                                          'false')
            self._publish()

    def _on_demand(self, msg: Bool) -> None:
        self._engaged(self.latch.on_demand(msg.data))

    def _srv_estop(self, request, response):
        self._engaged(self.latch.trigger('the ~/estop service was called'))
        response.success, response.message = True, 'emergency stop latched'
        return response

    def _srv_release(self, request, response):
        was = self.latch.active
        ok, message = self.latch.release()
        if ok and was:
            self._release()
            self._node.get_logger().info(message)
            self._publish()
        response.success, response.message = ok, message
        return response


class EstopFollower:
    """The controller's and the trajectory's view: stopped while either topic is true.

    ``on_change(stopped)`` is called when that changes.
    """

    def __init__(self, node: Node, on_change: Callable[[bool], None]) -> None:
        self.demand = False
        self.latched = False
        self._on_change = on_change
        node.create_subscription(Bool, DEMAND_TOPIC, self._on_demand, ESTOP_QOS)
        node.create_subscription(Bool, ACTIVE_TOPIC, self._on_active, ESTOP_QOS)

    @property
    def stopped(self) -> bool:
        return self.demand or self.latched

    def _update(self, demand: bool, latched: bool) -> None:
        before = self.stopped
        self.demand, self.latched = demand, latched
        if self.stopped != before:
            self._on_change(self.stopped)

    def _on_demand(self, msg: Bool) -> None:
        self._update(bool(msg.data), self.latched)

    def _on_active(self, msg: Bool) -> None:
        self._update(self.demand, bool(msg.data))
