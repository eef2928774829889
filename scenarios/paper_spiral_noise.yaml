# Article §4.2, Figs. 10-11: the spiral with Gaussian sensor noise, sigma = 0.5 on the position
# measurement (the article says "standard deviation of 0.5" and no unit: read as metres).
name: paper_spiral_noise
description: "Helix with zero-mean Gaussian position noise sigma = 0.5 m (article Figs. 10-11)"
duration_s: 30.0
control_period_s: 0.01
seed: 0
evaluation_start_s: 2.0

initial:
  position_m: [0.0, 1.0, 0.0]

reference:
  kind: helix
  radius_m: 1.0
  omega_radps: 0.5
  climb_mps: 0.25

noise:
  position_sigma_m: 0.5       # one number: the same sigma on x, y and z

controller:
  kind: ladrc_mpc
  mpc:
    Np: 50
    Nc: 10
