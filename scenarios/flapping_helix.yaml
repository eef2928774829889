# The article's helix (§4.2) scaled to what this aircraft can fly (docs/autopilot.md): the
# article's r = 1 m at 0.5 m/s is ten times slower than the slowest level flight of the
# flapping airframe (about 4.4 m/s, `fwa-mj trim flapping_helix --envelope`), and its 1 m
# circle is ten times tighter than the tightest turn the rudder can coordinate. Scaled: speed
# x 10 (0.5 -> 5 m/s), radius x 15 (1 -> 15 m, a 9.6 deg bank, well inside the rudder's
# range), the article's climb rate kept (0.25 m/s); started on the path at the cruise speed.
name: flapping_helix
description: "The article's helix scaled to the flapping aircraft: r 15 m, 5 m/s, 0.25 m/s climb"
duration_s: 30.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [5.0, 0.0, 0.25]
reference:
  kind: helix
  radius_m: 15.0
  omega_radps: 0.3333333333333333   # 5 m/s along +x at t = 0, turning left
  climb_mps: 0.25
  center_m: [0.0, 15.0, 0.0]
  phase_rad: -1.5707963267948966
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
