name: sobol-6.2
description: >
  Which of the friction law's A, B, C (Table 6.5) drives which shift-quality metric of the
  PID 1-2 upshift: Sobol' first-order and total indices from a Saltelli design of 256 base
  samples (256 x 5 = 1280 runs).
scenarios: shift-12
controllers: pid
runs: 256
seed: 63
sampling: monte_carlo
sensitivity: sobol
shift: 1
parameters:
  friction.mu_a: {distribution: normal, mean: 0.0631, sd: 0.01, source: "Table 6.5 A"}
  friction.mu_b: {distribution: normal, mean: 0.0504, sd: 0.01, source: "Table 6.5 B"}
  friction.mu_c: {distribution: truncated_normal, mean: 0.033, sd: 0.01, low: 0.0, source: "Table 6.5 C, cut at 0"}
metrics: [duration_s, oncoming_torque_peak, peak_jerk, vdv, map]
overlay_runs: 0
