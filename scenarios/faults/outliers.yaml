# Fault: 5 mm position noise with 1 % of readings (per sensor and period) off by 100 sigma.
# Expected: completes, with worse numbers (LADRC's high-gain LESO, w0 = 60, passes outliers on).
name: fault_outliers
description: "100-sigma outliers in 1 % of the readings"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference: {kind: helix, radius_m: 1.0, omega_radps: 0.5, climb_mps: 0.25}
disturbance:
  force: [{kind: sinusoid, amplitude: [0.3, 0.2, 0.1], frequency_hz: 0.5}]
  torque: [{kind: sinusoid, amplitude: [0.03, 0.02, 0.01], frequency_hz: 0.5}]
noise: {position_sigma_m: 0.005}
faults: {outlier_probability: 0.01, outlier_sigma: 100.0}
expect: {status: completed, max_position_rmse_m: 0.5}
