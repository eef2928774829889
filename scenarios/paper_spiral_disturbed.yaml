# Article §4.2, Figs. 4-9, Eq. 29: the spiral under sinusoidal force and torque disturbances.
# The headline scenario: `fwa-mj run` with no argument flies this one.
name: paper_spiral_disturbed
description: "Helix with the article's sinusoidal o1/o2 disturbances (Eq. 29)"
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

disturbance:
  force_frame: world
  force:                      # o1 = [0.3, 0.2, 0.1] sin(pi t) m/s^2
    - kind: sinusoid
      amplitude: [0.3, 0.2, 0.1]
      frequency_hz: 0.5       # sin(pi t) is 0.5 Hz
      phase_rad: 0.0
  torque:                     # o2 = [0.03, 0.02, 0.01] sin(pi t) rad/s^2
    - kind: sinusoid
      amplitude: [0.03, 0.02, 0.01]
      frequency_hz: 0.5

controller:
  kind: ladrc_mpc
  mpc:
    Np: 50
    Nc: 10
