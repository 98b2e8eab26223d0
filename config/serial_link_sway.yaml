# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --scenario experiment --output config/serial_link_sway.yaml
# (13697 candidates in 371 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty, Section 5's scenario with the vehicle's sway):
#   tracking RMSE [0.06971, 0.04984] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.06971, 0.04984], worst [0.06972, 0.04984] rad
#   Section 4.2 step: overshoot [3.991e-06, 0.007308] rad, torque pk-pk after settling [0.0002513, 7.094e-05] N m
#   held still in still water, torque pk-pk after settling: [1.236e-08, 3.138e-09] N m at q = (0, 0) rad; [0.0003132, 8.054e-05] N m at q = (1.571, 0) rad; [3.553e-15, 4.775e-16] N m at q = (1.571, 1.571) rad; [1.325e-10, 3.353e-11] N m at q = (0, 0) rad on the arm 10 % lighter
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9952)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link_sway.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [2.8154, 2.0864]                 # [1/s]
    k1: [0.24732, 0.24242]              # [rad/s^2]
    k2: [5.0447, 26.016]                # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.033766, 0.021783]         # [rad/s]
    mbar: [0.385, 0.053314]             # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_lead_time: 0.0052175          # [s] TDE estimate carried ahead
    reference_lead_time: [0.18348, 0.2482] # [s] reference preview
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
