# Mock arm defaults: the paper's arm (Tables 1-2) in water, sea state 2 waves, and the
# Section 4.3 model uncertainty.
/**/mock_hardware:
  ros__parameters:
    joints: [joint1, joint2]
    mode: realtime             # realtime | lockstep
    rate_hz: 1000.0            # [Hz]
    lockstep_timeout: 0.05     # [s] wall time
    command_timeout: 0.1       # [s] then the servos hold position
    initial_positions: [0.01, 0.01]  # [rad], 0 = hanging down
    torque_limits: [28.0, 11.0]  # [N m]
    waves_enabled: true
    wave_height: 0.2           # [m] Hs
    wave_period: 3.0           # [s] Tp
    wave_depth: 1.0            # [m]
    wave_bands: 50
    wave_seed: 1
    wave_spectrum: jonswap     # jonswap | pm
    sway_amplitude: 0.0        # [m] the vehicle's sway, 0 = fixed base (Section 5: 0.02)
    sway_frequency: 1.5        # [Hz]
    uncertainty: [0.1, 0.1, -0.1, 0.2]  # [dM, dC, dD, dG]
    position_noise: 0.0        # [rad] std
    velocity_noise: 0.0        # [rad/s] std
    quantise_encoder: false
    noise_seed: 0
    hold_kp: 300.0             # [N m/rad]
    hold_kd: 20.0              # [N m s/rad]
    hold_ki: 600.0             # [N m/(rad s)]
    rt_priority: 50            # SCHED_FIFO priority of the 1 kHz loop (0 = normal)
    gripper_object_at: -1.0    # [rad] an object in the jaws stops the gripper closing; < 0: none
    serial_port: ''            # set for serial (firmware) mode
    baud: 9600                 # [bit/s]
    fault_garbage_prob: 0.0    # serial mode fault injection, per frame
    fault_bitflip_prob: 0.0
    fault_drop_prob: 0.0
    fault_stall: false
    fault_disconnect_s: 1.0    # [s] how long ~/disconnect unplugs the device
    estop_action: hold         # topic mode, emergency stop: hold | disable
