"""The arm's hardware facts, in one place.  Pure constants.

Every other module takes these from here: the control core (torque limits), the codec (the
encoder scaling and the ranges a frame may carry), the driver (limits it enforces), the
mock (the plant's actuators) and the parameter specs (defaults and bounds).

The arm: joint 1 (shoulder) on a Harmonic Drive FHA-14C-100, joint 2 (elbow) on an
FHA-11C-100, a gripper on an RSF-11B.  Joint angles [rad], 0 = the link hanging straight
down; joint 2 is measured relative to link 1 (the paper's Figure 2).
"""

import enum
import math

N_JOINTS = 2
JOINT_NAMES = ('joint1', 'joint2')  # default names: shoulder, elbow
ACTUATORS = ('FHA-14C-100', 'FHA-11C-100')
GRIPPER_ACTUATOR = 'RSF-11B'

PEAK_TORQUE_NM = (28.0, 11.0)  # [N m] datasheet peak output torque per joint
MAX_SPEED_RPM = 58.0  # [r/min] at the output, both FHA-C-100
MAX_SPEED_RAD_S = MAX_SPEED_RPM * 2.0 * math.pi / 60.0  # 6.07 rad/s
MAX_POSITION_RAD = 4.0 * math.pi  # [rad] +-2 turns either way: the arm's cables allow no more
COUNTS_PER_REV = 800_000  # output encoder: 2000 p/rev x4 quadrature x100 reduction
RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV  # 7.854e-6 rad

# What a reference or a feedback sample may plausibly carry; beyond these a message is
# refused as corrupt or hostile, never followed.
MAX_REFERENCE_VELOCITY = MAX_SPEED_RAD_S  # [rad/s] no actuator can follow a faster one
MAX_REFERENCE_ACCEL = 100.0  # [rad/s^2] about 20x the paper's Eq. 21 peak
MAX_EFFORT_NM = 2.0 * max(PEAK_TORQUE_NM)  # [N m] a measured torque beyond this is corrupt
MAX_CLOCK_SKEW_S = 1.0  # [s] a stamp further ahead of the node's clock is refused
DIAGNOSTICS_PERIOD_S = 1.0  # [s] every node publishes its /diagnostics status this often
# [bytes] a serialised joint_states message longer than this is refused before it is decoded:
# 64 KiB carries about 2000 joints, a 10^5-name message costs the loop tens of ms to decode.
MAX_JOINT_STATE_BYTES = 65536
# What the RS232 link must achieve before the driver calls it degraded (WARN): the STATE
# rate at least this share of the wire's limit, and the driver's last-byte-to-publish
# latency p99 (over the last 100+ frames) at most this [ms], a tenth of a 9600 bps frame.
MIN_STATE_RATE_SHARE = 0.9
# A STATE rate above this share of the wire's limit cannot come over the configured baud:
# the board runs faster than the driver was told (its samples would be misdated): ERROR.
MAX_STATE_RATE_SHARE = 1.1
MAX_DRIVER_LATENCY_P99_MS = 2.0
# How much faster than nominal a UART's bit clock may run [-]: RS232 links work within about
# +-2 % per side; the shortest interval the wire can carry a frame in is its nominal time
# less this share.
UART_BAUD_TOLERANCE = 0.03

# Effective joint inertia about each joint [kg m^2], (min, max), the range the discrete-time
# check assumes: the paper's arm in water (added mass included), M11 spanning 0.82-2.27 over
# q2 and M22 = 0.194 (the mock's plant), widened by +-10 % for the Section 4.3 uncertainty.
INERTIA_BOUNDS_KGM2 = ((0.74, 2.50), (0.17, 0.22))


class ServoMode(enum.IntEnum):
    """What one servo is doing (the STATUS frame's mode byte uses these values)."""

    DISABLED = 0  # no torque
    TORQUE = 1  # following torque commands
    HOLD = 2  # safe state: holding position locally
    FAULT = 3  # latched fault: holding position until cleared


# The modes in which a COMMAND acts (PROTOCOL.md: it returns a holding servo to torque mode).
COMMAND_ACTS = (ServoMode.TORQUE, ServoMode.HOLD)
COMMAND_ACTS_NAMES = tuple(m.name for m in COMMAND_ACTS)
