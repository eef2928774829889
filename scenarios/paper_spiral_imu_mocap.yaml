# The article's helix (paper_spiral) flown on what an indoor flight computer sees: an
# ICM-42688-P-class IMU at 1 kHz and motion capture at 100 Hz (0.5 mm, 5 ms late), fused by
# Mahony's attitude filter and a linear Kalman filter with a delayed-measurement update
# (docs/design.md §13). Compare with paper_spiral (estimator: truth).
name: paper_spiral_imu_mocap
description: "Article helix on IMU + motion capture + Mahony / Kalman filter (docs/design.md §13)"
duration_s: 30.0
control_period_s: 0.01
seed: 0
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference:
  kind: helix
  radius_m: 1.0
  omega_radps: 0.5
  climb_mps: 0.25
  center_m: [0.0, 0.0, 0.0]
sensors:
  imu: {enabled: true, rate_hz: 1000.0}   # datasheet error model (defaults)
  mocap: {enabled: true, rate_hz: 100.0, sigma_m: 0.0005, latency_s: 0.005}
estimator:
  kind: kf
controller:
  kind: ladrc_mpc
  mpc:
    Np: 50
    Nc: 10
