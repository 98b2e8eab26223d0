# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --output config/serial_link.yaml
# (6849 candidates in 115 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.06441, 0.04852] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.06457, 0.04881], worst [0.06506, 0.04923] rad
#   Section 4.2 step: overshoot [0, 0.01153] rad, torque pk-pk after settling [0.0168, 0.01756] N m
#   held still in still water, torque pk-pk after settling: [1.67e-08, 4.272e-09] N m at q = (0, 0) rad; [5.963e-06, 1.627e-06] N m at q = (1.571, 0) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9919)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [0.8492, 1.3514]                 # [1/s]
    k1: [3.3519, 14.296]                # [rad/s^2]
    k2: [7.7963, 4.9926]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.15, 0.3951]               # [rad/s]
    mbar: [0.4325, 0.0486]              # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
