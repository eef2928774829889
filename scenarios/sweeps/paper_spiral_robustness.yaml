# Robustness of LADRC-MPC on the article's disturbed helix (paper_spiral_disturbed), reduced
# plant: model mismatch (mass and inertia), a stronger Eq. 29 disturbance, position noise,
# actuator lag and the LESO bandwidth, drawn together (Monte-Carlo, 200 samples).
#   fwa-mj sweep scenarios/sweeps/paper_spiral_robustness.yaml
# The summary lists the failures, which parameter they depend on most, and the command that
# reflies any one sample alone (fwa-mj sweep ... --sample K).
name: paper_spiral_robustness
description: "LADRC-MPC on the disturbed helix under model mismatch, noise, lag and w0"
scenario: ../paper_spiral_disturbed.yaml
plant: reduced
controller: ladrc_mpc
samples: 200
seed: 2024
# A sample succeeds when it completes with a position RMSE within 10 cm (the nominal run:
# 1.8 cm); diverged and invalid samples fail too.
success_rmse_m: 0.1

parameters:
  - kind: uniform             # the plant flies m * mass_scale; the controller keeps m
    key: plant.mass_scale
    low: 0.5
    high: 2.6                 # 2.6: weight 15.3 N, beyond the 15 N force limit
  - kind: uniform             # Ix, Iy, Iz all scaled by one factor
    key: plant.inertia_scale
    low: 0.5
    high: 2.0
  - kind: uniform             # article Eq. 29's o1 amplitude times this factor
    key: disturbance.force[0].amplitude
    apply: scale
    name: o1_scale
    low: 0.0
    high: 10.0
  - kind: uniform             # the same for o2
    key: disturbance.torque[0].amplitude
    apply: scale
    name: o2_scale
    low: 0.0
    high: 10.0
  - kind: uniform             # zero-mean Gaussian position noise, same sigma on x, y, z
    key: noise.position_sigma_m
    low: 0.0
    high: 0.02
  - kind: uniform             # first-order actuator lag time constant
    key: plant.limits.lag_s
    low: 0.0
    high: 0.12                # 0.1 s alone diverges (tilt) on the nominal aircraft
  - kind: uniform             # LESO bandwidth (the loader rejects w0 above ~66 at ts = 0.01 s)
    key: controller.ladrc.w0_radps
    low: 20.0
    high: 65.0
