# Controller gains tuned for the link: 9600 bps: sample period 18.75 ms, latency 28.6 ms.
# Found by: uwmanip-sim tune --baud 9600 --seed 3 --output config/serial_link.yaml
# (13697 candidates in 439 s, batched engine).
# Figures in the link simulation (uwmanip-sim, waves and model uncertainty):
#   tracking RMSE [0.05153, 0.03671] rad (search seed), on seeds [101, 102, 103, 104]: mean [0.05163, 0.03691], worst [0.05209, 0.03726] rad
#   Section 4.2 step: overshoot [0.000198, 0.049] rad, torque pk-pk after settling [0.03848, 0.01785] N m
#   held still in still water, torque pk-pk after settling: [2.482e-07, 6.324e-08] N m at q = (0, 0) rad; [0.0005205, 0.000142] N m at q = (1.571, 0) rad; [3.619e-09, 1.681e-09] N m at q = (1.571, 1.571) rad; [5.066e-09, 1.291e-09] N m at q = (0, 0) rad on the arm 10 % lighter
#   saturated share (tracking) [0, 0]; discrete-time check: warn (coupled pole radius 0.9952)
# Load with:
#   ros2 run uwmanip controller --ros-args --params-file config/serial_link.yaml
/**/controller:
  ros__parameters:
    law: tde_nrlsmc
    c: [1.64, 2.3231]                   # [1/s]
    k1: [0.016719, 10.439]              # [rad/s^2]
    k2: [12.18, 1.8198]                 # [rad/s^2]
    k3: [0.0, 0.0]                      # [1/s^2]
    alpha: [0.5, 0.5]                   # [-]
    delta: [0.046469, 0.21864]          # [rad/s]
    mbar: [0.47825, 0.047993]           # [kg m^2]
    fin_form: continuous
    lead_time: 0.0  # [s] no latency compensation
    tde_lead_time: 0.0042917          # [s] TDE estimate carried ahead
    tde_torque_source: effort  # the driver reports the torque applied over each interval
    feedback_timeout: 0.2      # [s] ~10 state frames
    check_latency: 0.0286    # [s] sample to torque on the link, for the diagnostics' check
