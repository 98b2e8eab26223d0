# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --output config/serial_link.yaml
# (13697 candidates in 332 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.03828, 0.02743] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.03826, 0.02755], worst [0.0386, 0.02781] rad
#   Section 4.2 step: overshoot [0.0002585, 0.03106] rad, torque pk-pk after settling [0.0008507, 0.0003724] N m
#   held still in still water, torque pk-pk after settling: [1.619e-08, 4.14e-09] N m at q = (0, 0) rad; [0.0002014, 5.422e-05] N m at q = (1.571, 0) rad; [2.842e-14, 2.325e-15] N m at q = (1.571, 1.571) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [4.0515, 3.0539]                 # [1/s]
    k1: [0.050851, 0.012415]            # [rad/s^2]
    k2: [7.9304, 44.628]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.06694, 0.01461]           # [rad/s]
    mbar: [0.39151, 0.022027]           # [kg m^2]
    fin_form: paper
    lead_time: 0.028625              # [s] latency compensation
    tde_lead_time: 0.015273          # [s] TDE estimate carried ahead
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
