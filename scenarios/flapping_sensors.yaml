# Level flight at 5 m/s by the wings alone on a flight computer's sensors (docs/design.md §13):
# a 1 kHz IMU (the datasheet error model) and motion capture through the Kalman filter, the
# airspeed from the air-data probe; the flight's 1.5 m/s side gust at t = 10 s.
name: flapping_sensors
description: "flapping_cruise on IMU + motion capture + Kalman filter"
duration_s: 20.0
control_period_s: 0.01
seed: 0
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [5.0, 0.0, 0.0]
reference:
  kind: cruise
  speed_mps: 5.0
sensors:
  imu: {enabled: true, rate_hz: 1000.0}
  mocap: {enabled: true, rate_hz: 100.0, sigma_m: 0.0005, latency_s: 0.005}
estimator:
  kind: kf
plant:
  kind: mujoco
  limits:   # the LADRC-MPC's wrench limits (--controller ladrc_mpc): the allocator's authority
    force_N: [5.0, 5.0, 10.0]
    moment_Nm: [0.172, 0.109, 0.088]
  mujoco:
    actuation: flapping
    wind:
      terms:
        - kind: step_gust
          amplitude: [0.0, 1.5, 0.0]   # m/s, world frame
          onset_s: 10.0
          duration_s: 1.0
controller:
  kind: ornithopter_tecs
  # the settings the article's LADRC-MPC flies with here (fwa-mj run NAME --controller
  # ladrc_mpc; README, "What the rig found"): force_direction and w0 = 3 rad/s
  attitude_reference:
    mode: force_direction
  ladrc:
    w0_radps: 3.0
