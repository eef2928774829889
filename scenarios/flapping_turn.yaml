# A level coordinated turn by the wings alone (docs/design.md §12): radius 10 m at 5 m/s (a
# circle in 12.6 s), so the textbook bank is atan(V^2 / (g r)) = 14.3 deg, left wing down,
# flown by the ornithopter autopilot (docs/autopilot.md: the turn is rudder-limited, and the
# rudder's side force makes the bank it needs larger than the textbook's). No gust.
# `--controller ladrc_mpc` flies the article's LADRC-MPC as in flapping_cruise.yaml:
# - attitude_reference force_direction: bank to point the demanded force (no body-y force);
# - w0 = 3 rad/s (wc = 0.75 rad/s) instead of 60: the drive answers in 0.15-0.18 s, and the
#   limits below are what the allocator can give about the level trim, so the controller's
#   saturation model is not a fiction. The moment limits are that authority as
#   `python tools/pitch_balance.py scenarios/SCENARIO.yaml` computes it (docs/design.md §12,
#   "Pitch balance"): per axis the largest moment the allocator meets at the trim.
name: flapping_turn
description: "Level coordinated turn, radius 10 m at 5 m/s, on the wings and tail alone"
duration_s: 20.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [5.0, 0.0, 0.0]
reference:
  kind: helix
  radius_m: 10.0
  omega_radps: 0.5          # 5 m/s along +x at t = 0, turning left
  climb_mps: 0.0
  center_m: [0.0, 10.0, 0.0]
  phase_rad: -1.5707963267948966
plant:
  kind: mujoco
  limits:
    force_N: [5.0, 5.0, 10.0]
    moment_Nm: [0.172, 0.108, 0.088]   # roll, pitch, yaw: the allocator's authority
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
