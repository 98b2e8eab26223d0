# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --samples 8192 --keep 24 --seed 3 --output config/serial_link.yaml
# (12161 candidates in 140 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.05493, 0.0398] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.05506, 0.04004], worst [0.05558, 0.0404] rad
#   Section 4.2 step: overshoot [5.979e-05, 7.482e-05] rad, torque pk-pk after settling [0.0002504, 8.587e-05] N m
#   held still in still water, torque pk-pk after settling: [9.302e-09, 2.353e-09] N m at q = (0, 0) rad; [0.0001745, 4.587e-05] N m at q = (1.571, 0) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9964)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.1743, 1.6664]                 # [1/s]
    k1: [0.5348, 0.1125]                # [rad/s^2]
    k2: [5.2764, 38.4738]               # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.0798, 0.0642]             # [rad/s]
    mbar: [0.5086, 0.0391]              # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
