# Article §4.2, Figs. 4-7: 3-D spiral (helix) tracking without disturbance.
# The article gives no helix numbers: r = 1 m, w = 0.5 rad/s, vz = 0.25 m/s are the rig's (docs/design.md §8).
# The aircraft starts at (0, 1, 0) while the helix starts at (1, 0, 0): the run opens with a transient.
name: paper_spiral
description: "Helix r = 1 m, w = 0.5 rad/s, vz = 0.25 m/s from (0, 1, 0), no disturbance (article §4.2)"
duration_s: 30.0
control_period_s: 0.01
seed: 0
evaluation_start_s: 2.0

initial:
  position_m: [0.0, 1.0, 0.0]
  euler_deg: [0.0, 0.0, 0.0]

reference:
  kind: helix
  radius_m: 1.0
  omega_radps: 0.5
  climb_mps: 0.25
  center_m: [0.0, 0.0, 0.0]

controller:
  kind: ladrc_mpc
  mpc:
    Np: 50
    Nc: 10
