# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --output config/serial_link_sway.yaml
# (13697 candidates in 432 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.09563, 0.06842] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.09562, 0.06842], worst [0.09563, 0.06843] rad
#   Section 4.2 step: overshoot [8.005e-05, 0.0447] rad, torque pk-pk after settling [0.000427, 0.000125] N m
#   held still in still water, torque pk-pk after settling: [4.039e-09, 1.015e-09] N m at q = (0, 0) rad; [0.0003817, 9.718e-05] N m at q = (1.571, 0) rad; [3.553e-15, 2.811e-16] N m at q = (1.571, 1.571) rad; [3.545e-11, 8.863e-12] N m at q = (0, 0) rad on the arm 10 % lighter
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.1372, 2.6819]                 # [1/s]
    k1: [0.074796, 0.091854]            # [rad/s^2]
    k2: [6.4285, 97.234]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.070378, 0.010769]         # [rad/s]
    mbar: [0.32831, 0.013069]           # [kg m^2]
    fin_form: continuous
    lead_time: 0.028625              # [s] latency compensation
    tde_lead_time: 0.0  # [s] no TDE extrapolation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
