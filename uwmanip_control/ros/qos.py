"""The QoS profiles of every uwmanip topic (one place; doc/nodes.md lists them per topic)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Every topic of the project: reliable, volatile, keep last 100 (100 ms at 1 kHz).
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
# The reference is latched (transient local, last 1): a controller that starts late, or
# restarts, gets the current reference point at once.  History lives in the publisher, so a
# dead trajectory node leaves nothing stale behind.
REFERENCE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Each node's complete parameter set on ``~/parameters`` (rcl_interfaces/ParameterEvent with
# every current value in ``new_parameters``), latched: a recorder that starts late still gets
# the values in force, and ``ros2 bag record`` keeps every change.
PARAMETERS_QOS = REFERENCE_QOS
