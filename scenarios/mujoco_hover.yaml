# Hover at 1 m on the flapping MuJoCo ornithopter: the wingbeat is the only disturbance.
# What it shows: how much the 5.5 Hz wing ripple (about 12 N peak against a 5.9 N weight)
# shakes the fuselage, what the LESO makes of it, and what the actuators must supply.
# `fwa-mj trim scenarios/mujoco_hover.yaml` prints the cycle-averaged wing forces of this setup.
name: mujoco_hover
description: "Hold (0, 0, 1) m on the flapping MuJoCo plant; the wingbeat is the disturbance"
duration_s: 10.0
control_period_s: 0.01
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 0.0, 1.0]
reference:
  kind: step
  start_m: [0.0, 0.0, 1.0]
  target_m: [0.0, 0.0, 1.0]
plant:
  kind: mujoco
  limits:
    force_N: [15.0, 15.0, 15.0]
    moment_Nm: [0.5, 0.5, 0.5]
    lag_s: 0.0
  mujoco:
    model: models/ornithopter.xml
    timestep_s: 0.0005        # 36 physics steps per wingbeat; control every 20 steps
    integrator: RK4
    flapping:
      amplitude_deg: 30.0
      bias_deg: 5.0
      pitch_down_deg: 0.0     # flat on the downstroke
      pitch_up_deg: 45.0      # feathered on the upstroke
    aero:
      wings: true
      fuselage: true
      tail: true
      strips: 10
      coefficients: flat_plate
controller:
  kind: ladrc_mpc
