# Serial driver defaults for the arm's servo board on RS232.  Use a stable path:
#   ros2 run uwmanip serial_driver --ros-args --params-file config/serial_driver.yaml \
#     -p port:=/dev/serial/by-id/usb-FTDI_..._if00-port0
/**/serial_driver:
  ros__parameters:
    port: /dev/ttyUSB0         # read-only at runtime
    baud: 9600                 # [bit/s] read-only at runtime, 8N1
    joints: [joint1, joint2]
    servo_ids: [0, 1]          # protocol channel of each joint
    torque_limits: [28.0, 11.0]  # [N m] FHA-14C-100 / FHA-11C-100 peaks
    command_timeout: 0.1       # [s] then HOLD is sent (the firmware also holds on its own)
    state_timeout: 0.25        # [s] then a link fault is reported
    heartbeat_period: 0.1      # [s]
    reconnect_initial: 0.1     # [s] first reconnect delay
    reconnect_max: 5.0         # [s] cap of the doubling backoff
    autostart: inactive        # port open, servos disabled until activate (or ~/enable)
    rt_priority: 50            # SCHED_FIFO priority of the reader thread (0 = normal)
    gripper_open: 0.0          # [rad]
    gripper_closed: 1.5        # [rad]
    gripper_tolerance: 0.02    # [rad] gripper/status says arrived this close
    gripper_stall_time: 2.5    # [s] ... and stalled after this long without progress
    position_offsets: [0.0, 0.0]  # [rad] servo angle at each joint's zero (~/set_zero)
    directions: [1, 1]         # +1 / -1: the servo's sign in the joint convention
    gripper_offset: 0.0        # [rad]
    gripper_direction: 1
    estop_action: hold         # emergency stop: hold | disable (the ESTOP frame)
    position_limits: [-1.9, 1.9, -2.4, 2.4]  # [rad] the URDF limits (config/uwmanip.urdf)
    velocity_limits: [6.073745796940267, 6.073745796940267]  # [rad/s] 58 r/min, the most
