# Controller defaults: the paper's Table 3 (TDE-NRLSMC), epsilon = 5 for the sign laws, and the
# elbow's Mbar 0.05 (Table 3: 0.1).
# Load with: ros2 run uwmanip controller --ros-args --params-file config/controller.yaml
/**/controller:
  ros__parameters:
    joints: [joint1, joint2]
    law: tde_nrlsmc            # smc | nrlsmc | tde_smc | tde_nrlsmc
    c: 5.0                     # [1/s] sliding-surface slope
    k1: 3.0                    # [rad/s^2]
    k2: 6.0                    # [rad/s^2]
    k3: 0.0                    # [1/s^2] linear term (the paper's k)
    alpha: 0.5                 # [-]
    delta: 0.01                # [rad/s]
    fin_form: paper            # paper (s/delta, Eq. 10) | continuous (s delta^(alpha-1))
    lead_time: 0.0             # [s] latency compensation, 0 = off
    tde_lead_time: 0.0         # [s] TDE extrapolation, 0 = off
    reference_lead_time: [0.0, 0.0]  # [s] reference preview per joint, 0 = off
    epsilon: 5.0               # [rad/s^2] sign law gain
    mbar: [0.1, 0.05]          # [kg m^2] TDE inertia Mbar (Table 3: 0.1; the elbow's 0.1 rings
                               # with the elbow straight: doc/controller.md, "Mbar")
    torque_limits: [28.0, 11.0]  # [N m] FHA-14C-100 / FHA-11C-100 peaks
    delay_samples: 1           # TDE delay lambda [samples]
    accel_cutoff_hz: 0.0       # [Hz] 0 = no filter
    feedback_timeout: 0.1      # [s]
    max_sample_age: 0.1        # [s] an older sample gets no command (0 = off)
    reference_timeout: 0.5     # [s] silence reported as a timeout
    reference_horizon: 0.1     # [s] extrapolation past a point that came at or after its time
    reference_stall: 0.1       # [s] silence after which the reference slows to its last point
    reference_stop_distance: 0.03  # [rad] furthest the reference goes past the last point
    blend_time: 0.2            # [s] bumpless transfer time constant, shortest reference join
    join_speed: 0.3            # [rad/s] a reference join's offset moves at most this fast
    join_acceleration: 1.0     # [rad/s^2] and accelerates at most this much
    join_from_arm: true        # join the reference from the arm when torque begins to act
    require_arm_state: true    # command only while servo_modes shows torque acting
    inertia_bounds: [0.74, 2.5, 0.17, 0.22]  # [kg m^2] for the discrete-time check
    allow_unstable_gains: false  # gains the check calls UNSTABLE are refused
    check_latency: 0.0         # [s] sample-to-torque latency for the discrete-time check
    publish_study_topics: true
    tde_torque_source: effort  # effort (JointState.effort) | command
    position_limits: [-1.75, 1.75, -2.25, 2.25]  # [rad] soft limits (config/uwmanip.urdf)
    soft_limit_k_position: 10.0  # [1/s] soft-limit band (URDF safety_controller)
    soft_limit_k_velocity: 20.0  # [N m s/rad]
