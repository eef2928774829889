# Fault: the aircraft is 30 % heavier than the controller thinks, and LADRC's b0 is wrong (2
# instead of 1). The LESO lumps both into its total disturbance.
# Expected: completes; the numbers show how much it costs.
name: fault_model_mismatch
description: "Mass +30 % and b0 = 2 against a true input gain of 1"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque: [{kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}]
plant: {mass_scale: 1.3}
controller: {ladrc: {b0: 2.0}}
expect: {status: completed, max_position_rmse_m: 0.1}
