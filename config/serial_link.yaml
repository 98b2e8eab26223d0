# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --output config/serial_link.yaml
# (13697 candidates in 359 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.03163, 0.02247] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.03151, 0.02271], worst [0.03186, 0.02311] rad
#   Section 4.2 step: overshoot [0.0009055, 0.02481] rad, torque pk-pk after settling [0.008808, 0.003996] N m
#   held still in still water, torque pk-pk after settling: [1.451e-08, 3.667e-09] N m at q = (0, 0) rad; [0.0003418, 9.235e-05] N m at q = (1.571, 0) rad; [6.793e-12, 3.132e-12] N m at q = (1.571, 1.571) rad; [7.773e-11, 1.963e-11] N m at q = (0, 0) rad on the arm 10 % lighter
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9953)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [3.3588, 2.2905]                 # [1/s]
    k1: [0.416, 0.05406]                # [rad/s^2]
    k2: [5.7964, 22.541]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.12461, 0.017449]          # [rad/s]
    mbar: [0.55729, 0.045989]           # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_lead_time: 0.0054513          # [s] TDE estimate carried ahead
    reference_lead_time: [0.070221, 0.22953] # [s] reference preview
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
