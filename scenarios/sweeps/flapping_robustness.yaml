# Robustness of the ornithopter autopilot (docs/autopilot.md) on flapping_cruise, the wings
# alone: model mismatch (mass, inertia), a stronger side gust, position noise, and the flight
# computer's aerodynamic database built with other wing coefficients than the plant flies
# (plant.mujoco.allocation.coefficients: the autopilot's map and the allocator's), drawn
# together; the grid's two database choices times the random draws.
#   fwa-mj sweep scenarios/sweeps/flapping_robustness.yaml --workers 2
name: flapping_robustness
description: "Ornithopter autopilot on flapping_cruise: mismatch, gust, noise, database coefficients"
scenario: ../flapping_cruise.yaml
plant: mujoco
controller: ornithopter_tecs
samples: 24
seed: 2026
# success: completed with a position RMSE within 0.5 m (the nominal flight: about 0.1 m)
success_rmse_m: 0.5

parameters:
  - kind: uniform
    key: plant.mass_scale
    low: 0.85
    high: 1.15
  - kind: uniform
    key: plant.inertia_scale
    low: 0.7
    high: 1.4
  - kind: uniform             # the 1.5 m/s side gust at t = 10 s times this factor
    key: plant.mujoco.wind.terms[0].amplitude
    apply: scale
    name: gust_scale
    low: 0.0
    high: 3.0
  - kind: uniform
    key: noise.position_sigma_m
    low: 0.0
    high: 0.01
  - kind: grid                # the flight computer's database: the plant's coefficients, or not
    key: plant.mujoco.allocation.coefficients
    values: [null, dickinson1999]
