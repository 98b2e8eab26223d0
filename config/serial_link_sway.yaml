# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --samples 8192 --keep 24 --seed 2 --output config/serial_link_sway.yaml
# (12161 candidates in 134 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.09351, 0.0665] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.0935, 0.06649], worst [0.09352, 0.0665] rad
#   Section 4.2 step: overshoot [0.006848, 0] rad, torque pk-pk after settling [0.01705, 0.01363] N m
#   held still in still water, torque pk-pk after settling: [1.405e-07, 3.597e-08] N m at q = (0, 0) rad; [0.005678, 0.001454] N m at q = (1.571, 0) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9970)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.1271, 0.8008]                 # [1/s]
    k1: [0.4937, 0.5467]                # [rad/s^2]
    k2: [5.4441, 33.2133]               # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.2846, 0.279]              # [rad/s]
    mbar: [0.3759, 0.0522]              # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
