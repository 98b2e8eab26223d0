# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --output config/serial_link_sway.yaml --top 3
# (6849 candidates in 100 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.1166, 0.08475] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.1166, 0.08475], worst [0.1168, 0.08476] rad
#   Section 4.2 step: overshoot [0, 0.01631] rad, torque pk-pk after settling [0.04281, 0.01932] N m
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9981)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [1.0953, 1.1395]                 # [1/s]
    k1: [7.4565, 0.8573]                # [rad/s^2]
    k2: [32.2871, 37.7872]              # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.1391, 0.4875]             # [rad/s]
    mbar: [0.083, 0.031]                # [kg m^2]
    fin_form: paper
    lead_time: 0.028625              # [s] latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
