# A speed step by the wings alone (docs/autopilot.md): straight and level flight from the low
# end of the pitch-free envelope to 90 % of its top level-flight speed (`fwa-mj trim
# flapping_speed_step --envelope`: level flight from 4.5 to 7.0 m/s on the shipped airframe,
# so 4.5 -> 6.3 m/s), the reference point speeding up at t = 5 s. TECS trades the pitch for the
# speed and the frequency for the energy.
name: flapping_speed_step
description: "Level flight from 4.5 to 6.3 m/s (90 % of the top level-flight speed)"
duration_s: 20.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [4.5, 0.0, 0.0]
reference:
  kind: cruise
  speed_mps: 4.5
  speed_step_mps: 1.8
  speed_step_time_s: 5.0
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
