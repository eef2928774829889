# The article's altitude step (§4.1: z from 0 to 5 m) flown at cruise by the wings alone
# (docs/autopilot.md): straight flight at 5 m/s, the reference height steps by 5 m at t = 4 s.
# The autopilot shapes the step with the article's tracking differentiator (its climb-rate and
# vertical-acceleration bounds) and trades speed and height through TECS; the run's `step`
# metrics give the overshoot and the settling time.
name: flapping_altitude_step
description: "The article's 5 m altitude step at a 5 m/s cruise, wings and tail alone"
duration_s: 20.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [5.0, 0.0, 0.0]
reference:
  kind: cruise
  speed_mps: 5.0
  height_step_m: 5.0
  height_step_time_s: 4.0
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
