"""The emergency stop over ROS: the demand topic, the arm side's latch, services and state.

Topics (relative, so they follow the namespace; both std_msgs/Bool):

* ``emergency_stop``: the operator's demand; true stops everything at once.  Heard from any
  publisher: every node subscribes it twice, transient local (a latched demand made before
  the node started) and volatile (``ros2 topic pub`` as typed), each keeping the last
  ``DEMAND_DEPTH`` messages, so a ``true`` followed at once by ``false`` still latches (a
  stop is an event, not only the last value);
* ``emergency_stop/active``: published latched (reliable, transient local, keep last 1) by
  the arm's side (serial_driver, or mock_hardware in topic mode): true while its latched
  stop, or the servo board's own E-STOP, is in force.

The arm's side offers ``~/estop`` (std_srvs/Trigger: latch a stop) and ``~/release``
(std_srvs/Trigger: end it, refused while the demand is true).  The controller and the
trajectory follow both topics: stopped from a ``true`` demand until the arm's side has
answered it, and while ``emergency_stop/active`` is true; the controller commands nothing
until the arm's side has said whether a stop is latched (``EstopFollower.known``).
"""

from typing import Any, Callable, Dict, Optional, Tuple

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from uwmanip_control.core.estop import EstopLatch
from uwmanip_control.ros.qos import PARAMETERS_QOS

ESTOP_QOS = PARAMETERS_QOS  # latched: a node that starts late learns a stop at once
DEMAND_TOPIC = 'emergency_stop'
ACTIVE_TOPIC = 'emergency_stop/active'
DEMAND_DEPTH = 10  # demands kept per subscription until read: a true then false both count
# The demand's two subscriptions: latched (matches a transient-local publisher, and gets its
# last value at start) and volatile (matches every publisher, ``ros2 topic pub`` included).
DEMAND_QOS = (QoSProfile(depth=DEMAND_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, durability=ESTOP_QOS.durability),
              QoSProfile(depth=DEMAND_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST))


def subscribe_demand(node: Node, callback: Callable[[Bool], None]) -> None:
    """Hear ``emergency_stop`` from any publisher, latched or volatile (``DEMAND_QOS``).

    The latched subscription cannot match a volatile publisher, by design (the volatile one
    hears it): its "incompatible QoS" event is expected and not logged.
    """
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
    for qos in DEMAND_QOS:
        node.create_subscription(Bool, DEMAND_TOPIC, callback, qos,
                                 event_callbacks=quiet if qos.durability ==
                                 DurabilityPolicy.TRANSIENT_LOCAL else None)


class ArmEstop:
    """The arm side: latch on demand, ``~/estop`` or the board's own stop; ``~/release``.

    ``engage()`` is called once per latched stop (make the arm safe), ``release()`` when it
    ends (the servos keep holding until commanded).  ``emergency_stop/active`` is true while
    the latch or the board's E-STOP (``set_board``) is in force.  Callbacks run in the
    node's executor; ``board_latched`` and ``set_board`` in the serial reader's thread.
    """

    def __init__(self, node: Node, engage: Callable[[], None],
                 release: Callable[[], None]) -> None:
        self.latch = EstopLatch()
        self._node = node
        self._engage = engage
        self._release = release
        self._board = False  # the servo board's own E-STOP bit
        self._published: Optional[bool] = None
        self._pub = node.create_publisher(Bool, ACTIVE_TOPIC, ESTOP_QOS)
        subscribe_demand(node, self._on_demand)
        node.create_service(Trigger, '~/estop', self._srv_estop)
        node.create_service(Trigger, '~/release', self._srv_release)
        self._publish()

    @property
    def active(self) -> bool:
        """A stop is in force: the latch, or the board's own E-STOP."""
        return self.latch.active or self._board

    def board_latched(self) -> None:
        """Latch the system's stop for the board's own E-STOP (until ``~/release``)."""
        self._engaged(self.latch.trigger('the servo board latched its E-STOP'))

    def set_board(self, latched: bool) -> None:
        """Take the board's E-STOP bit from every STATE (publishes when ``active`` changes)."""
        self._board = bool(latched)
        self._publish()

    def report(self, values: Dict[str, Any], level: str, message: str) -> Tuple[str, str]:
        """Add the stop to the diagnostics ``values``; the (level, message) in force."""
        values['emergency_stop'] = self.active
        values['emergency_stop_board'] = self._board
        if self.latch.active:
            return 'error', f'emergency stop latched ({self.latch.reason})'
        if self._board:
            return 'error', 'emergency stop: the servo board still shows its E-STOP'
        return level, message

    def _publish(self) -> None:
        active = self.active
        if active != self._published:
            self._published = active
            self._pub.publish(Bool(data=active))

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
    """The controller's and the trajectory's view of the stop.

    Stopped while the demand or ``emergency_stop/active`` is true, and from a ``true``
    demand until the arm's side next says what it latched (a demand that turned false at
    once still stops until the arm's side has answered).  ``known``: the arm's side has
    said whether a stop is latched (its latched ``emergency_stop/active`` arrived).
    ``on_change(stopped)`` is called when ``stopped`` or ``known`` changes.
    """

    def __init__(self, node: Node, on_change: Callable[[bool], None]) -> None:
        self.demand = False
        self.latched = False
        self.pending = False  # a true demand the arm's side has not answered yet
        self.known = False
        self._on_change = on_change
        subscribe_demand(node, self._on_demand)
        node.create_subscription(Bool, ACTIVE_TOPIC, self._on_active, ESTOP_QOS)

    @property
    def stopped(self) -> bool:
        return self.demand or self.latched or self.pending

    def _update(self, demand: bool, latched: bool, pending: bool, known: bool) -> None:
        before = self.stopped, self.known
        self.demand, self.latched, self.pending, self.known = demand, latched, pending, known
        if (self.stopped, self.known) != before:
            self._on_change(self.stopped)

    def _on_demand(self, msg: Bool) -> None:
        demand = bool(msg.data)
        self._update(demand, self.latched, self.pending or demand, self.known)

    def _on_active(self, msg: Bool) -> None:
        self._update(self.demand, bool(msg.data), False, True)
