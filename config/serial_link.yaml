# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --output config/serial_link.yaml
# (13697 candidates in 606 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.04984, 0.0334] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.04992, 0.03357], worst [0.05039, 0.03388] rad
#   Section 4.2 step: overshoot [0.000116, 0.04975] rad, torque pk-pk after settling [0.0003635, 0.0001524] N m
#   held still in still water, torque pk-pk after settling: [5.199e-09, 1.304e-09] N m at q = (0, 0) rad; [0.000232, 6.179e-05] N m at q = (1.571, 0) rad; [3.553e-15, 2.839e-16] N m at q = (1.571, 1.571) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.7553, 2.9899]                 # [1/s]
    k1: [0.01236, 0.18634]              # [rad/s^2]
    k2: [7.7166, 99.519]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.12606, 0.15681]           # [rad/s]
    mbar: [0.42677, 0.011634]           # [kg m^2]
    fin_form: paper
    lead_time: 0.028625              # [s] latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
