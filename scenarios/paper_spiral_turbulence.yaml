# The article's helix in moderate Dryden turbulence (MIL-HDBK-1797 low altitude, W20 = 30 kt),
# on either plant (fwa-mj run paper_spiral_turbulence --plant mujoco): the MuJoCo wings feel
# the gusts through their blade elements, the reduced plant through the quasi-steady wind wrench
# derived from them (docs/design.md §13). The helix climbs from 0 to 7.5 m, so the altitude
# floor of 3 m sets the scale lengths for the first 12 s; the airspeed (0.5 m/s along the
# helix) sits below the 1 m/s floor, where frozen turbulence is a modelling choice.
name: paper_spiral_turbulence
description: "Article helix in moderate Dryden turbulence, either plant (docs/design.md §13)"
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
  center_m: [0.0, 0.0, 0.0]
wind:
  turbulence: {severity: moderate, altitude_floor_m: 3.0, airspeed_floor_mps: 1.0}
controller:
  kind: ladrc_mpc
  mpc:
    Np: 50
    Nc: 10
