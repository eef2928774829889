# Level flight at 5 m/s by the wings alone in moderate Dryden turbulence (MIL-HDBK-1797 low
# altitude, W20 = 30 kt; docs/design.md §13): the wings feel the gusts through their blade
# elements, the autopilot through its air-data reading.
name: flapping_turbulence
description: "Level flight at 5 m/s, wings alone, moderate Dryden turbulence"
duration_s: 20.0
control_period_s: 0.01
seed: 0
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 10.0]
  velocity_mps: [5.0, 0.0, 0.0]
reference:
  kind: cruise
  start_m: [0.0, 0.0, 10.0]
  speed_mps: 5.0
wind:
  turbulence: {severity: moderate, altitude_floor_m: 3.0, airspeed_floor_mps: 1.0}
plant:
  kind: mujoco
  limits:   # the LADRC-MPC's wrench limits (--controller ladrc_mpc): the allocator's authority
    force_N: [5.0, 5.0, 10.0]
    moment_Nm: [0.172, 0.109, 0.088]
  mujoco:
    actuation: flapping
controller:
  kind: ornithopter_tecs
  # the settings the article's LADRC-MPC flies with here (fwa-mj run NAME --controller
  # ladrc_mpc; README, "What the rig found"): force_direction and w0 = 3 rad/s
  attitude_reference:
    mode: force_direction
  ladrc:
    w0_radps: 3.0
