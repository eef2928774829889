# The article's helix (docs/design.md §8) flown on the flapping MuJoCo ornithopter, with a gust.
# The controller is designed on the rigid-body model; here the wings really flap, their lift is
# physics (not a command), and a 1 s, 2 m/s side gust hits at t = 12 s.
name: mujoco_spiral
description: "Helix on the flapping MuJoCo plant, with a 2 m/s side gust at 12 s"
duration_s: 30.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference:
  kind: helix
  radius_m: 1.0
  omega_radps: 0.5
  climb_mps: 0.25
plant:
  kind: mujoco
  mujoco:
    timestep_s: 0.0005
    integrator: RK4
    wind:
      terms:
        - kind: step_gust
          amplitude: [0.0, 2.0, 0.0]   # m/s, world frame
          onset_s: 12.0
          duration_s: 1.0
controller:
  kind: ladrc_mpc
