# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --output config/serial_link_sway.yaml
# (13697 candidates in 300 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.08187, 0.0583] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.08186, 0.0583], worst [0.08188, 0.05831] rad
#   Section 4.2 step: overshoot [7.473e-05, 0.03849] rad, torque pk-pk after settling [0.0001052, 2.994e-05] N m
#   held still in still water, torque pk-pk after settling: [5.642e-09, 1.437e-09] N m at q = (0, 0) rad; [0.0002575, 6.631e-05] N m at q = (1.571, 0) rad; [5.684e-14, 9.241e-15] N m at q = (1.571, 1.571) rad
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9952)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [4.2246, 2.707]                  # [1/s]
    k1: [0.081594, 0.01043]             # [rad/s^2]
    k2: [5.6255, 52.727]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.16262, 0.011993]          # [rad/s]
    mbar: [0.29239, 0.022987]           # [kg m^2]
    fin_form: paper
    lead_time: 0.028625              # [s] latency compensation
    tde_lead_time: 0.014995          # [s] TDE estimate carried ahead
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
