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
    goal_speed: 0.5            # [rad/s] a goal (~/goal, ~/tool_goal) moves no joint faster
    goal_acceleration: 1.0     # [rad/s^2] nor accelerates one more
    goal_tolerance: 0.02       # [rad] arrived once the move ended and the arm is this close
    elbow: nearest             # tool goals: positive | negative | nearest (to the reference)
