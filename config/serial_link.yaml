# Controller gains for the real arm over the 9600 bps RS232 link (53.3 Hz state frames,
# about 28.6 ms from sample to torque).  The Table 3 defaults chatter at 22.9 / 13.0 N m
# pk-pk there and the discrete-time check calls them unstable; these gains were chosen
# per joint, Mbar first, in `uwmanip-sim compare --link 9600` (README, "What the link
# costs").  Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    mbar: [0.4, 0.08]          # [kg m^2] shoulder up (rho ~0.16-0.54), elbow down (rho ~0.4)
    c: 3.0                     # [1/s]
    k1: 3.0                    # [rad/s^2]
    k2: 6.0                    # [rad/s^2]
    k3: 0.0
    alpha: 0.5
    delta: 0.1                 # [rad/s] wider boundary layer: kappa = 15.5 1/s, kappa*dt = 0.29
    fin_form: continuous       # s delta^(alpha-1) inside the layer
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286      # [s] sample to torque on the link, for the diagnostics' check
