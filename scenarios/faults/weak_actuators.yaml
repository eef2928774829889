# Fault: actuator force limits (5 N per axis) below the aircraft's weight (0.6 kg x 9.8 = 5.88 N).
# Expected: it cannot hold altitude, sinks, and the position-error bound ends the run.
name: fault_weak_actuators
description: "Force limits below the weight: the aircraft sinks"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque: [{kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}]
plant:
  limits: {force_N: 5.0}
expect: {status: diverged, reason_contains: "position error"}
