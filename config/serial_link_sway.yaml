# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --output config/serial_link_sway.yaml
# (13697 candidates in 623 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.09032, 0.06443] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.09031, 0.06443], worst [0.09033, 0.06444] rad
#   Section 4.2 step: overshoot [9.535e-05, 0.04814] rad, torque pk-pk after settling [0.0002634, 7.867e-05] N m
#   held still in still water, torque pk-pk after settling: [4.428e-09, 1.117e-09] N m at q = (0, 0) rad; [0.000343, 8.71e-05] N m at q = (1.571, 0) rad; [3.553e-15, 2.758e-15] N m at q = (1.571, 1.571) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.2915, 3.4629]                 # [1/s]
    k1: [0.042366, 0.14077]             # [rad/s^2]
    k2: [6.8021, 99.614]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.38025, 0.10745]           # [rad/s]
    mbar: [0.33869, 0.013404]           # [kg m^2]
    fin_form: paper
    lead_time: 0.028625              # [s] latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
