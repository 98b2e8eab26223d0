# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --latency-margin 0.006 --output config/serial_link.yaml
# (13697 candidates in 416 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.05641, 0.04024] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.05654, 0.04045], worst [0.05706, 0.04082] rad
#   Section 4.2 step: overshoot [0.0003031, 0.04976] rad, torque pk-pk after settling [0.0007614, 0.0002968] N m
#   held still in still water, torque pk-pk after settling: [4.674e-09, 1.168e-09] N m at q = (0, 0) rad; [0.0003153, 8.343e-05] N m at q = (1.571, 0) rad; [3.553e-15, 1.559e-15] N m at q = (1.571, 1.571) rad; [2.371e-11, 5.924e-12] N m at q = (0, 0) rad on the arm 10 % lighter
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.5444, 2.3694]                 # [1/s]
    k1: [0.074571, 0.08416]             # [rad/s^2]
    k2: [7.3588, 100.0]                 # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.18962, 0.01233]           # [rad/s]
    mbar: [0.39135, 0.011521]           # [kg m^2]
    fin_form: continuous
    lead_time: 0.028625              # [s] latency compensation
    tde_lead_time: 0.0  # [s] no TDE extrapolation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
