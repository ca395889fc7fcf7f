name: six-shifts
description: >
  Every shift under PID over the friction law's spread (A, B, C of Table 6.5, C cut at 0) on
  the plant: how often each shift completes, and its quality, with the TCU's nominal belief.
scenarios: [shift-12, shift-23, shift-34, shift-43, shift-32, shift-21]
controllers: pid
runs: 200
seed: 5
sampling: monte_carlo
shift: 1
parameters:
  friction.mu_a: {distribution: normal, mean: 0.0631, sd: 0.01, source: "Table 6.5 A"}
  friction.mu_b: {distribution: normal, mean: 0.0504, sd: 0.01, source: "Table 6.5 B"}
  friction.mu_c: {distribution: truncated_normal, mean: 0.033, sd: 0.01, low: 0.0, source: "Table 6.5 C, cut at 0"}
metrics: [duration_s, peak_jerk, map, vdv, output_torque_overshoot_pct]
overlay_runs: 0
