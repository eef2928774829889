# Slow flight by the wings alone (docs/design.md §12), in place of a hover: `fwa-mj trim
# flapping_slow --envelope` finds no hover (with the body level the best still-air trim leaves
# 3.6 N of the 5.9 N weight unmet; pitched 40-60 deg nose-up the wings' force would carry the
# weight, but its centre of pressure then lies far enough behind the centre of mass to pitch
# the nose down by about 0.8 N m, and in still air the tail has nothing to answer with), and its
# lowest feasible level speed is 4.5 m/s. So: level flight along +x at 4.5 m/s (a helix of 1 km
# radius, no climb), started at that speed, no gust, flown by the ornithopter autopilot
# (docs/autopilot.md); `--controller ladrc_mpc` flies the article's controller as in
# flapping_cruise.yaml (force_direction, w0 = 3 rad/s), whose moment limits below are the
# allocator's authority at the 4.5 m/s trim (`python
# tools/pitch_balance.py scenarios/flapping_slow.yaml`, docs/design.md §12, "Pitch balance").
name: flapping_slow
description: "Level flight at 4.5 m/s, the lowest speed the envelope trims, on the wings alone"
duration_s: 20.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [4.5, 0.0, 0.0]
reference:
  kind: helix
  radius_m: 1000.0
  omega_radps: 0.0045       # 4.5 m/s along +x at t = 0
  climb_mps: 0.0
  center_m: [0.0, 1000.0, 0.0]
  phase_rad: -1.5707963267948966
plant:
  kind: mujoco
  limits:
    force_N: [5.0, 5.0, 10.0]
    moment_Nm: [0.124, 0.071, 0.074]   # roll, pitch, yaw (see the top)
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
