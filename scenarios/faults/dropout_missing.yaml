# Fault: every sensor is missing (NaN) for 200 ms at t = 10 s.
# LADRC-MPC: the LESO runs open loop and the force mapping keeps the last attitude, but the MPC
# has no state: each tick falls back on its last plan (then holds), and 20 failures in a row
# (controller.mpc.max_failures, default 20 = 200 ms) end the run as diverged with that reason.
# Raise max_failures to ride the gap out; the PID holds its last reading and completes.
name: fault_dropout_missing
description: "All sensors missing for 200 ms: the MPC's failure budget runs out"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque: [{kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}]
faults: {dropout_start_s: 10.0, dropout_duration_s: 0.2, dropout_mode: missing}
expect: {status: diverged, reason_contains: "MPC failure streak"}
