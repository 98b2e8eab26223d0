# Reference defaults: Eq. 21, q_r1 = 0.6 sin(t - 10), q_r2 = 0.2 sin(t - 10).
/**/trajectory:
  ros__parameters:
    joints: [joint1, joint2]
    profile: sine              # sine | setpoint | hold
    amplitude: [0.6, 0.2]      # [rad]
    frequency: 1.0             # [rad/s]
    phase: -10.0               # [rad]
    offset: 0.0                # [rad]
    target: [1.5707963267948966, 1.5707963267948966]  # [rad] setpoint (Section 4.2)
    move_duration: 2.0         # [s]
    rate_hz: 100.0             # [Hz]
    lookahead: 0.5             # [s] points published this long before their time
    blend_time: 1.0            # [s]
    start_time: -1.0           # [s] < 0: t = 0 at the first tick
    start_from: profile        # profile | reference (join the controller's held reference)
    start_wait: 2.0            # [s] start_from reference: wait this long, then the profile
    position_limits: [-1.75, 1.75, -2.25, 2.25]  # [rad] every profile and target inside
    speed_limits: 0.5          # [rad/s] goals are planned at it, trajectories refused beyond
    acceleration_limits: 1.0   # [rad/s^2] likewise
    goal_tolerance: 0.02       # [rad] arrived once the move ended and the arm is this close
    elbow: nearest             # tool goals: positive | negative | nearest (to the reference)
    jog_speed: 0.2             # [rad/s] a jog moves no joint faster
    jog_tool_speed: 0.05       # [m/s] a tool jog moves the tool no faster
    jog_timeout: 0.2           # [s] the deadman: the jog comes to rest this long after the last
    jog_tool_stamped: false    # ~/jog_tool takes TwistStamped instead of Twist
