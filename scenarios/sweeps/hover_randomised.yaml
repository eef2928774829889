# The hover task of the Gymnasium environments (fwa_mj/Hover-v1, fwa_mj/HoverReduced-v1;
# docs/rl.md) and a sweep like any other: hold (0, 0, 1) m for 10 s from a random start
# (position, velocity, attitude, body rates), with a random mass and inertia, a steady wind and
# sensor noise. Episode i of the environments is sample i of this sweep; the 20 samples below
# are the evaluation episodes (training draws the indices after them), so
#   fwa-mj sweep scenarios/sweeps/hover_randomised.yaml --set plant.kind=reduced \
#       --set controller.kind=pid
# flies the rig's PID on exactly the episodes tools/train_ppo.py evaluates its policy on.
name: hover_randomised
description: "Hover at (0, 0, 1) m from a random start, mass, inertia, wind and sensor noise"
scenario: ../mujoco_hover.yaml
samples: 20
seed: 2026
overrides:
  # the task ends when the aircraft is 1 m from the hover point (the scenario's own 20 m bound
  # would let a falling aircraft earn 2 s of alive bonus)
  divergence.max_position_error_m: 1.0
  # a steady wind term for the parameters below to set (none in the base scenario)
  wind.terms: [{kind: constant, value: [0.0, 0.0, 0.0]}]

parameters:
  - {kind: uniform, key: "initial.position_m[0]", low: -0.3, high: 0.3, name: x0_m}
  - {kind: uniform, key: "initial.position_m[1]", low: -0.3, high: 0.3, name: y0_m}
  - {kind: uniform, key: "initial.position_m[2]", low: 0.7, high: 1.3, name: z0_m}
  - {kind: uniform, key: "initial.velocity_mps[0]", low: -0.3, high: 0.3, name: vx0_mps}
  - {kind: uniform, key: "initial.velocity_mps[1]", low: -0.3, high: 0.3, name: vy0_mps}
  - {kind: uniform, key: "initial.velocity_mps[2]", low: -0.3, high: 0.3, name: vz0_mps}
  - {kind: uniform, key: "initial.euler_deg[0]", low: -10.0, high: 10.0, name: roll0_deg}
  - {kind: uniform, key: "initial.euler_deg[1]", low: -10.0, high: 10.0, name: pitch0_deg}
  - {kind: uniform, key: "initial.euler_deg[2]", low: -45.0, high: 45.0, name: yaw0_deg}
  - {kind: uniform, key: "initial.body_rates_radps[0]", low: -0.5, high: 0.5, name: p0_radps}
  - {kind: uniform, key: "initial.body_rates_radps[1]", low: -0.5, high: 0.5, name: q0_radps}
  - {kind: uniform, key: "initial.body_rates_radps[2]", low: -0.5, high: 0.5, name: r0_radps}
  - kind: uniform             # the plant flies m * mass_scale; a controller keeps m
    key: plant.mass_scale
    low: 0.8
    high: 1.2
  - kind: uniform             # Ix, Iy, Iz all scaled by one factor
    key: plant.inertia_scale
    low: 0.8
    high: 1.25
  - {kind: uniform, key: "wind.terms[0].value[0]", low: -1.5, high: 1.5, name: wind_x_mps}
  - {kind: uniform, key: "wind.terms[0].value[1]", low: -1.5, high: 1.5, name: wind_y_mps}
  - {kind: uniform, key: "wind.terms[0].value[2]", low: -0.5, high: 0.5, name: wind_z_mps}
  - {kind: uniform, key: noise.position_sigma_m, low: 0.0, high: 0.005}
  - {kind: uniform, key: noise.velocity_sigma_mps, low: 0.0, high: 0.02}
  - {kind: uniform, key: noise.attitude_sigma_rad, low: 0.0, high: 0.01}
  - {kind: uniform, key: noise.body_rate_sigma_radps, low: 0.0, high: 0.05}
