# mujoco_hover with the controller on an IMU: the wingbeat shakes the accelerometer (its
# specific force swings far from g every beat) and Mahony's filter, which takes the
# accelerometer for gravity, reads part of that as tilt. Position and velocity stay the
# measurement chain's (estimator: complementary), so what the attitude estimate does shows
# alone. estimation.attitude_mean_error_rad in metrics.json is the bias (docs/design.md §13).
name: mujoco_hover_imu
description: "mujoco_hover on IMU attitude (Mahony): how the wingbeat biases the estimate"
duration_s: 10.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 1.0]
reference:
  kind: step
  start_m: [0.0, 0.0, 1.0]
  target_m: [0.0, 0.0, 1.0]
plant:
  kind: mujoco
sensors:
  imu: {enabled: true, rate_hz: 1000.0}   # 2 physics steps per sample
estimator:
  kind: complementary
  attitude: {kp_radps: 1.0, ki_radps2: 0.25, accel_reference: normalized}
controller:
  kind: ladrc_mpc
