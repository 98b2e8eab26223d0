# Test data, not a shipped config: the set shipped as config/serial_link_sway.yaml until a
# larger search found a better one without latency compensation.  It passes the check with
# lead_time = the link latency, so it is the serial-chain test of the compensation
# (test_serial_nodes.py).  Its header below is as tune wrote it.
# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --output config/serial_link_sway.yaml
# (6849 candidates in 100 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.1134, 0.08198] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.1134, 0.08198], worst [0.1135, 0.08199] rad
#   Section 4.2 step: overshoot [7.812e-05, 0.000261] rad, torque pk-pk after settling [0.05004, 0.01791] N m
#   held still in still water, torque pk-pk after settling: [2.748e-05, 6.971e-06] N m at q = (0, 0) rad; [0.01788, 0.004694] N m at q = (1.571, 0) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9971)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [1.2202, 0.9215]                 # [1/s]
    k1: [5.0344, 0.4615]                # [rad/s^2]
    k2: [18.8474, 40.0]                 # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.1675, 0.2476]             # [rad/s]
    mbar: [0.1355, 0.0326]              # [kg m^2]
    fin_form: continuous
    lead_time: 0.028625              # [s] latency compensation
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
