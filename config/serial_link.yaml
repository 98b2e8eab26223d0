# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --keep 6 --generations 80 --output config/serial_link.yaml
# (34817 candidates in 892 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.04608, 0.03292] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.04611, 0.03308], worst [0.04655, 0.03339] rad
#   Section 4.2 step: overshoot [0.0001577, 0.03095] rad, torque pk-pk after settling [0.001111, 0.0004708] N m
#   held still in still water, torque pk-pk after settling: [1.242e-08, 3.135e-09] N m at q = (0, 0) rad; [0.0002681, 7.165e-05] N m at q = (1.571, 0) rad; [7.105e-15, 1.695e-15] N m at q = (1.571, 1.571) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.4981, 2.771]                  # [1/s]
    k1: [1.2314, 9.6556]                # [rad/s^2]
    k2: [4.2114, 11.408]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.24363, 0.36973]           # [rad/s]
    mbar: [0.58006, 0.046303]           # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
