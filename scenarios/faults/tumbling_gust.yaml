# Fault: a 0.2 s torque gust of 300 rad/s^2 about x at t = 5 s (4.5 N m on Ix = 0.015, nine
# times the 0.5 N m the actuators have): it rolls the aircraft past 85 deg.
# Expected: diverged, the attitude bound held past its 0.2 s persistence time.
name: fault_tumbling_gust
description: "A roll gust far beyond the moment authority tumbles the aircraft"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque:
    - {kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}
    - {kind: step_gust, amplitude: [300.0, 0.0, 0.0], onset_s: 5.0, duration_s: 0.2}
expect: {status: diverged, reason_contains: "tilt"}
