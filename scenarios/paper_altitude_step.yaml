# Article §4.1, Fig. 3: altitude step from 0 to 5 m, no disturbance, 10 s.
# Every key is documented in README.md ("Scenario format"); omitted keys take their defaults.
name: paper_altitude_step
description: "Altitude step 0 -> 5 m without disturbance (article §4.1, Fig. 3)"
duration_s: 10.0
control_period_s: 0.01        # ts, article Table 2
seed: 0
evaluation_start_s: 2.0       # metrics window starts after the transient

aircraft:                     # article Table 1
  mass_kg: 0.6
  gravity_mps2: 9.8
  inertia_kgm2: [0.015, 0.015, 0.030]
  half_span_m: 0.55
  wing_area_m2: 0.32
  flap_frequency_hz: 5.5

initial:
  position_m: [0.0, 0.0, 0.0]
  euler_deg: [0.0, 0.0, 0.0]

reference:
  kind: step
  start_m: [0.0, 0.0, 0.0]
  target_m: [0.0, 0.0, 5.0]
  time_s: 0.0

plant:
  kind: reduced               # or mujoco (the flapping MJCF ornithopter)
  limits:
    force_N: [15.0, 15.0, 15.0]   # the article gives none: docs/design.md §9 defaults
    moment_Nm: [0.5, 0.5, 0.5]
  reduced:
    substeps: 10              # RK4 sub-steps per control period

controller:
  kind: ladrc_mpc             # or pid, or custom
  ladrc:
    w0_radps: 60.0            # article Table 2
    wc_ratio: 0.25            # wc = 0.25 w0 (article §3.1.1)
    b0: 1.0
    td_r_mps2: null           # null: derived from the force limits (docs/design.md §4)
    discretization: euler     # as the article; zoh is the exact form
    force_mapping: exact      # exact inverse; small_angle is the corrected Eq. 14
  mpc:
    Np: 50                    # Table 2 prints Np = 10, N = 50: swapped, since Nc <= Np
    Nc: 10
    Q: [10.0, 10.0, 10.0]
    R: [10.0, 10.0, 10.0]
    S: [20.0, 20.0, 20.0]
    du_max_Nm: [0.1, 0.1, 0.1]
    terminal_constraint: false
