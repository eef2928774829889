# Fault: every sensor freezes for 200 ms at t = 10 s (the last reading repeats).
# Expected: completes; the position error grows during the freeze and recovers.
name: fault_dropout_hold
description: "All sensors hold their last reading for 200 ms at t = 10 s"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque: [{kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}]
faults: {dropout_start_s: 10.0, dropout_duration_s: 0.2, dropout_mode: hold}
expect: {status: completed, max_position_rmse_m: 0.5}
