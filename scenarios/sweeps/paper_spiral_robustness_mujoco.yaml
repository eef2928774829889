# The robustness study of paper_spiral_robustness.yaml on the flapping MuJoCo plant, where the
# wingbeat itself (about 12 N of 5.5 Hz ripple) is part of the total disturbance the LESO sees.
# Fewer samples and 15 s per sample: a MuJoCo sample costs several times a reduced one.
#   fwa-mj sweep scenarios/sweeps/paper_spiral_robustness_mujoco.yaml
name: paper_spiral_robustness_mujoco
description: "LADRC-MPC on the disturbed helix, MuJoCo plant: mismatch, wind, noise, lag, w0"
scenario: ../paper_spiral_disturbed.yaml
plant: mujoco
controller: ladrc_mpc
duration_s: 15.0
samples: 24
seed: 2024
# success: completed with a position RMSE within 15 cm (the nominal MuJoCo run: 2.1 cm)
success_rmse_m: 0.15
overrides:
  # a uniform wind term for the parameters below to vary (zero in the base scenario)
  plant.mujoco.wind.terms: [{kind: constant, value: [0.0, 0.0, 0.0]}]

parameters:
  - kind: uniform
    key: plant.mass_scale
    low: 0.8
    high: 1.25
  - kind: uniform
    key: plant.inertia_scale
    low: 0.7
    high: 1.4
  - kind: uniform             # article Eq. 29's o1 amplitude times this factor
    key: disturbance.force[0].amplitude
    apply: scale
    name: o1_scale
    low: 0.0
    high: 5.0
  - kind: uniform             # steady wind along x and y, m/s (world frame)
    key: plant.mujoco.wind.terms[0].value[0]
    name: wind_x_mps
    low: -2.0
    high: 2.0
  - kind: uniform
    key: plant.mujoco.wind.terms[0].value[1]
    name: wind_y_mps
    low: -2.0
    high: 2.0
  - kind: uniform
    key: noise.position_sigma_m
    low: 0.0
    high: 0.02
  - kind: uniform
    key: plant.limits.lag_s
    low: 0.0
    high: 0.03
  - kind: uniform
    key: controller.ladrc.w0_radps
    low: 30.0
    high: 65.0
