"""Every node's ROS interfaces, declared once: what doc/nodes.md lists and a test holds.

Plain data (no rclpy): each ``Interface`` is one topic a node publishes or subscribes, or
one service it offers, with its type, its QoS and what it carries.  ``test_interfaces.py``
starts each node in each of its modes and holds the ROS graph it makes equal to these
declarations (names, types, reliability and durability); ``doc/nodes.md`` is generated
from them and the parameter specs (``uwmanip_control.study.reference_docs``).  Names are
relative to the node's namespace; ``~/`` is the node's private namespace.
"""

import enum
from typing import Dict, List, NamedTuple, Tuple


class Kind(str, enum.Enum):
    PUBLISHES = 'publishes'
    SUBSCRIBES = 'subscribes'
    SERVICE = 'service'


class Qos(enum.Enum):
    """The QoS profiles (``ros/qos.py``), as (reliability, durability, history text)."""

    STREAM = ('reliable', 'volatile', 'keep last 100')
    LATCHED = ('reliable', 'transient local', 'keep last 1')
    # two subscriptions, one of each durability: hears latched and volatile publishers
    DEMAND = ('reliable', 'transient local and volatile', 'keep last 10')
    LATCHED_AND_STREAM = ('reliable', 'transient local and volatile', 'keep last 1 and 100')
    SYSTEM = ('reliable', 'volatile', "rcl's default")
    SERVICE = ('reliable', 'volatile', 'services')

    @property
    def text(self) -> str:
        return ', '.join(self.value)


class Interface(NamedTuple):
    kind: Kind
    name: str
    type: str  # noqa: A003 (the ROS interface type, package/kind/Name)
    qos: Qos
    description: str
    when: str = ''  # '' always; else the mode it exists in (``MODES``)


P, S, V = Kind.PUBLISHES, Kind.SUBSCRIBES, Kind.SERVICE
JS, F64A = 'sensor_msgs/msg/JointState', 'std_msgs/msg/Float64MultiArray'
JT, BOOL = 'trajectory_msgs/msg/JointTrajectory', 'std_msgs/msg/Bool'
TRIGGER, SETBOOL = 'std_srvs/srv/Trigger', 'std_srvs/srv/SetBool'
DIAG_STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'

COMMON = [
    Interface(P, '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', Qos.STREAM,
              "the node's status at 1 Hz: level, message and its values"),
    Interface(P, '~/parameters', 'rcl_interfaces/msg/ParameterEvent', Qos.LATCHED,
              'every parameter in force, after each change (for the bag)'),
]
ARM_ESTOP = [  # the arm's side of the emergency stop (ros/estop.py, ArmEstop)
    Interface(S, 'emergency_stop', BOOL, Qos.DEMAND, 'true from any publisher stops the '
              'arm and latches; false does not release'),
    Interface(P, 'emergency_stop/active', BOOL, Qos.LATCHED, 'whether a stop is latched'),
    Interface(V, '~/estop', TRIGGER, Qos.SERVICE, 'stop the arm and latch'),
    Interface(V, '~/release', TRIGGER, Qos.SERVICE, 'end a latched stop once no demand '
              'is true (the servos hold until the next command)'),
]
ESTOP_FOLLOWER = [  # ros/estop.py, EstopFollower
    Interface(S, 'emergency_stop', BOOL, Qos.DEMAND, 'a true demand stops this node at '
              'once'),
    Interface(S, 'emergency_stop/active', BOOL, Qos.LATCHED, "the arm side's latched stop"),
]
SERVO_MODES_OUT = Interface(P, 'servo_modes', DIAG_STATUS, Qos.LATCHED,
                            "each joint's servo mode, whether commands are accepted (and "
                            "why not), the arm side's position limits")
SERVO_MODES_IN = Interface(S, 'servo_modes', DIAG_STATUS, Qos.LATCHED,
                           "the arm side's modes, acceptance and position limits")

CONTROLLER = COMMON + ESTOP_FOLLOWER + [
    SERVO_MODES_IN,
    Interface(S, 'joint_states', JS, Qos.STREAM, 'position [rad], velocity [rad/s], effort '
              '= applied torque [N m] (optional), stamped at the sample; joints matched by '
              'name, extra joints ignored: the only feedback the law gets'),
    Interface(S, 'reference', JT, Qos.LATCHED_AND_STREAM, 'each point: positions, '
              'velocities, accelerations at the stamp plus its `time_from_start` (a zero '
              'stamp is now), increasing along the message; the quintic between points; a '
              'message is refused whole when one point is bad: points older than '
              '`reference_timeout`, more than 1 s ahead, or beyond 4 pi rad, 6.07 rad/s or '
              '100 rad/s^2 are refused and counted'),
    Interface(P, 'effort_controller/commands', F64A, Qos.STREAM, 'saturated torque [N m] in '
              "`joints` order, one per joint_states sample (ros2_control's "
              'JointGroupEffortController convention)'),
    Interface(P, '~/reference', JT, Qos.STREAM, 'the reference point the law used'),
    Interface(P, '~/reference_joint_states', JS, Qos.STREAM, 'position = q_r [rad], velocity '
              '= q_r dot [rad/s] of that point (for RViz)'),
    Interface(P, '~/error', JS, Qos.STREAM, 'position = e = q_r - q at the sample [rad], '
              'velocity = e dot [rad/s]'),
    Interface(P, '~/sliding_surface', JS, Qos.STREAM, "velocity = s = c e + e dot [rad/s], "
              "the law's (against the previewed reference, on the predicted state)"),
    Interface(P, '~/tde_estimate', JS, Qos.STREAM, 'effort = H hat [N m], the one the law '
              'used'),
    Interface(P, '~/torque_command', JS, Qos.STREAM, 'effort = unsaturated law output '
              '[N m]'),
    Interface(P, '~/torque_applied', JS, Qos.STREAM, 'effort = saturated, commanded torque '
              '[N m]'),
]

TRAJECTORY = COMMON + ESTOP_FOLLOWER + [
    SERVO_MODES_IN,
    Interface(P, 'reference', JT, Qos.LATCHED, '`joint_names`, one point: positions [rad], '
              'velocities [rad/s], accelerations [rad/s^2] at the stamp plus its '
              '`time_from_start` = `lookahead` (published that long ahead); the first message '
              'of a profile whose `start_time` lies within the lookahead also carries its '
              'points from `start_time` (or now) at `rate_hz`; nothing while '
              "`position_limits` are not inside the arm side's"),
    Interface(V, '~/restart', TRIGGER, Qos.SERVICE, 'begin the profile at t = 0 now, joined '
              'from the current reference over `blend_time`; refused while paused'),
    Interface(S, 'controller/reference', JT, Qos.STREAM, 'the point the controller holds, to '
              'start from (until it arrives or `start_wait` passes)', 'start_from reference'),
    Interface(S, 'joint_states', JS, Qos.STREAM, "the arm's joints by the URDF's names, for "
              'the tool pose (a sample is decoded only when a pose is due)'),
    Interface(S, '~/goal', JS, Qos.STREAM, 'a joint goal: positions [rad] by joint name (a '
              'subset keeps the others where they are); a rest-to-rest move within '
              '`speed_limits` and `acceleration_limits`, made the setpoint profile'),
    Interface(S, '~/tool_goal', 'geometry_msgs/msg/PointStamped', Qos.STREAM, 'a tool goal '
              "in `arm_base_link`, in the arm's x-z plane: the inverse kinematics (`elbow`), "
              'then a joint goal'),
    Interface(S, '~/joint_trajectory', JT, Qos.STREAM, 'a waypoint trajectory: points with '
              '`time_from_start`, positions and optionally velocities and accelerations, '
              'joints by name (a subset keeps the others); `header.stamp` 0 starts it now; '
              'one point at time 0 is a joint goal (doc/controller.md)'),
    Interface(S, '~/jog', JS, Qos.STREAM, 'jog: velocities [rad/s] by joint name (the '
              'others come to rest), within `jog_speed`, held `jog_timeout` (the deadman)'),
    Interface(S, '~/jog_tool', 'geometry_msgs/msg/Twist', Qos.STREAM, 'jog the tool: '
              '`linear.x`, `linear.z` [m/s] in `arm_base_link`, within `jog_tool_speed`, held '
              '`jog_timeout`; stopping at the limits and the singular poses', 'twist jog'),
    Interface(S, '~/jog_tool', 'geometry_msgs/msg/TwistStamped', Qos.STREAM, 'as above, '
              'stamped (`teleop_twist_joy` with `publish_stamped_twist`)', 'stamped jog'),
    Interface(P, '~/goal_status', DIAG_STATUS, Qos.LATCHED, "the goal's or trajectory's "
              'state (value `state`: scheduled, moving, settling, arrived, aborted, refused; '
              '`points_passed`: k/n of a trajectory) and, in the message, why'),
    Interface(P, '~/tool_pose', 'geometry_msgs/msg/PoseStamped', Qos.STREAM, "the gripper's "
              "pose in `arm_base_link` (the URDF's root) at most at `rate_hz`, stamped as "
              'the sample: the tool point at the end of link 2, pitched about -y'),
]

GRIPPER_STATUS = Interface(P, 'gripper/status', DIAG_STATUS, Qos.LATCHED, "the latest "
                           'gripper command: value `state` moving, arrived (within '
                           '`gripper_tolerance`) or stalled (short of it, not moving: an '
                           'object in the jaws?), `target`, `position` [rad]')

MOCK_HARDWARE = COMMON + [
    Interface(V, '~/reset', TRIGGER, Qos.SERVICE, 'put the simulated arm back at its '
              'initial state'),
    Interface(P, 'joint_states', JS, Qos.STREAM, 'the simulated arm at 1 kHz (position, '
              'velocity, applied effort), and `gripper_joint` (position; velocity and effort '
              'NaN)', 'topic'),
    Interface(S, 'gripper/command', 'std_msgs/msg/Float64', Qos.STREAM, 'gripper position '
              "[rad], within the URDF's gripper limits", 'topic'),
    GRIPPER_STATUS._replace(when='topic'),
    Interface(S, 'effort_controller/commands', F64A, Qos.STREAM, 'joint torques [N m]',
              'topic'),
    SERVO_MODES_OUT._replace(when='topic'),
    Interface(P, '/clock', 'rosgraph_msgs/msg/Clock', Qos.STREAM, 'simulated time, one '
              'step per command', 'lockstep'),
    Interface(V, '~/disconnect', TRIGGER, Qos.SERVICE, 'unplug the pty for a while (a '
              'drill)', 'serial'),
    Interface(V, '~/servo_alarm', TRIGGER, Qos.SERVICE, "latch a servo fault in the mock "
              "firmware (a drill)", 'serial'),
] + [i._replace(when='topic') for i in ARM_ESTOP]

LIFECYCLE = [(name, srv, text) for name, srv, text in (
    ('change_state', 'ChangeState', 'configure, activate, deactivate, cleanup, shutdown'),
    ('get_state', 'GetState', 'the current state'),
    ('get_available_states', 'GetAvailableStates', 'every state'),
    ('get_available_transitions', 'GetAvailableTransitions', 'the transitions from here'),
    ('get_transition_graph', 'GetAvailableTransitions', 'the whole graph'))]

SERIAL_DRIVER = COMMON + ARM_ESTOP + [
    SERVO_MODES_OUT,
    Interface(P, 'joint_states', JS, Qos.STREAM, 'per STATE frame while configured: '
              "stamped at the sample instant (receipt less the frame's wire time, never "
              'closer to the one before than the wire carries frames), in the joint '
              'convention (calibrated); effort = torque applied over the last interval '
              "(from the firmware's ack), empty while a servo holds or is disabled; and "
              "`gripper_joint`, as of the board's latest STATUS (1 Hz; velocity and effort "
              'NaN)'),
    GRIPPER_STATUS,
    Interface(S, 'effort_controller/commands', F64A, Qos.STREAM, 'torques [N m] in `joints` '
              'order, sent while active; clamped to `torque_limits`, NaN/Inf refused; never '
              'queued: the newest waits in a one-slot mailbox while the wire is busy'),
    Interface(S, 'gripper/command', 'std_msgs/msg/Float64', Qos.STREAM, 'gripper position '
              '[rad], within [gripper_open, gripper_closed]'),
    Interface(V, '~/enable', SETBOOL, Qos.SERVICE, 'true: activate (enable the servos); '
              "false: deactivate and disable them; answered on the board's word"),
    Interface(V, '~/gripper', SETBOOL, Qos.SERVICE, 'true: open, false: close'),
    Interface(V, '~/clear_faults', TRIGGER, Qos.SERVICE, "clear the servos' and the "
              "driver's latched faults"),
    Interface(V, '~/set_zero', TRIGGER, Qos.SERVICE, 'calibration: the current pose '
              'becomes q = 0 (`position_offsets`, `gripper_offset` set at once; the reply '
              'gives the line for the params file); refused while torque is commanded'),
    Interface(P, '~/transition_event', 'lifecycle_msgs/msg/TransitionEvent', Qos.SYSTEM,
              'each lifecycle transition (managed node)'),
] + [Interface(V, f'~/{name}', f'lifecycle_msgs/srv/{srv}', Qos.SERVICE, text)
     for name, srv, text in LIFECYCLE]

NODES: Dict[str, List[Interface]] = {'controller': CONTROLLER, 'trajectory': TRAJECTORY,
                                     'mock_hardware': MOCK_HARDWARE,
                                     'serial_driver': SERIAL_DRIVER}
# The modes an interface may exist in, per node: (mode label, what selects it).
MODES: Dict[str, Tuple[Tuple[str, str], ...]] = {
    'trajectory': (('start_from reference', 'start_from: reference'),
                   ('twist jog', 'jog_tool_stamped: false (the default)'),
                   ('stamped jog', 'jog_tool_stamped: true')),
    'mock_hardware': (('topic', 'serial_port empty (joint_states and commands on topics)'),
                      ('lockstep', "serial_port empty and mode: lockstep"),
                      ('serial', 'serial_port set (the firmware on a pty)')),
}


def of(node: str, modes: Tuple[str, ...] = ()) -> List[Interface]:
    """Return the interfaces ``node`` has in ``modes`` (those always there, and the modes')."""
    return [i for i in NODES[node] if not i.when or i.when in modes]
