# Level flight by the wings alone (docs/design.md §12): the MuJoCo ornithopter with no motors,
# its flap drive (frequency, amplitude per side), elevator and rudder flown by the ornithopter
# autopilot (docs/autopilot.md). A nearly straight path (a helix of 1 km radius, no climb) at
# 5 m/s, started at that speed; a 1 s, 1.5 m/s side gust at t = 10 s. The speed stays the one
# the rig's rows have always flown here, so they stay comparable; the aircraft's least-power
# speed lies higher (`fwa-mj trim flapping_cruise --envelope`).
# `--controller ladrc_mpc` flies the article's LADRC-MPC through the control allocator with two
# changes a designer of a flapping aircraft would make, said here because they are design
# choices, not tuning to a number:
# - attitude_reference force_direction: bank to point the demanded force (no body-y force);
# - w0 = 3 rad/s (wc = 0.75 rad/s) instead of 60: the drive answers in 0.15-0.18 s, and the
#   limits below are what the allocator can give about the level trim, so the controller's
#   saturation model is not a fiction. The moment limits are that authority as
#   `python tools/pitch_balance.py scenarios/SCENARIO.yaml` computes it (docs/design.md §12,
#   "Pitch balance"): per axis the largest moment the allocator meets at the trim. With the
#   article's values (w0 = 60, heading law, 15 N / 0.5 N m) it diverges sooner (README).
name: flapping_cruise
description: "Level flight at 5 m/s on the wings and tail alone, 1.5 m/s side gust at 10 s"
duration_s: 20.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 0.0]
  velocity_mps: [5.0, 0.0, 0.0]
reference:
  kind: helix
  radius_m: 1000.0
  omega_radps: 0.005        # 5 m/s along +x at t = 0
  climb_mps: 0.0
  center_m: [0.0, 1000.0, 0.0]
  phase_rad: -1.5707963267948966
plant:
  kind: mujoco
  limits:
    force_N: [5.0, 5.0, 10.0]
    moment_Nm: [0.172, 0.108, 0.088]   # roll, pitch, yaw: the allocator's authority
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
