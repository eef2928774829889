# Outdoors: a 10 m square at 10 m on GNSS (10 Hz, 1 m / 2 m sigma, 150 ms late) with a
# barometer (50 Hz, 0.1 m) and the IMU, fused by the Kalman filter's delayed update, in light
# Dryden turbulence with a 2 m/s steady wind from the west. No heading reference (no
# magnetometer): yaw is the integrated gyro (docs/design.md §13).
name: outdoor_gnss
description: "Waypoint square at 10 m on IMU + GNSS + barometer in light turbulence and wind"
duration_s: 30.0
control_period_s: 0.01
seed: 0
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 10.0]
reference:
  kind: waypoints
  points_m: [[0, 0, 10], [10, 0, 10], [10, 10, 10], [0, 10, 10], [0, 0, 10]]
  segment_s: 7.0
sensors:
  imu: {enabled: true}
  gnss: {enabled: true, rate_hz: 10.0, sigma_m: [1.0, 1.0, 2.0], latency_s: 0.15}
  barometer: {enabled: true, rate_hz: 50.0, sigma_m: 0.1, latency_s: 0.02}
estimator:
  kind: kf
wind:
  terms: [{kind: constant, value: [2.0, 0.0, 0.0]}]
  turbulence: {severity: light}
controller:
  kind: ladrc_mpc
