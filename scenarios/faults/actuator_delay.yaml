# Fault: every command reaches the actuators 3 control periods (30 ms) late.
# Expected: completes with a larger error.
name: fault_actuator_delay
description: "30 ms command transport delay"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque: [{kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}]
faults: {actuator_delay_periods: 3}
expect: {status: completed, max_position_rmse_m: 0.2}
