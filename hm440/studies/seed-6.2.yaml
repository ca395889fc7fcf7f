name: seed-6.2
description: >
  The seed's section 6.2: the PID 1-2 upshift 1000 times with the friction law's A, B, C
  (6.11) drawn from normal distributions (Table 6.5), on the plant's truth; the TCU keeps
  its nominal belief.
scenarios: shift-12
controllers: pid
runs: 1000
seed: 62
sampling: monte_carlo            # the seed's plain Monte Carlo
shift: 1
parameters:
  friction.mu_a: {distribution: normal, mean: 0.0631, sd: 0.01, source: "Table 6.5 A"}
  friction.mu_b: {distribution: normal, mean: 0.0504, sd: 0.01, source: "Table 6.5 B"}
  friction.mu_c: {distribution: normal, mean: 0.033, sd: 0.01, source: "Table 6.5 C"}
metrics: [duration_s, oncoming_torque_peak, peak_jerk, vdv, vdv_weighted, map, output_torque_overshoot_pct]
overlay_runs: 100
seed_results:
  duration_s: {mode: 0.68, max: 0.71, source: "section 6.2, Fig. 6.46: very likely around 0.68 s, up to 0.71 s"}
  oncoming_torque_peak: {mode: 145, source: "Fig. 6.47: most likely around 145 N m, a few above 150"}
  peak_jerk: {min: 8, max: 13, mode: 12, source: "Fig. 6.48: within 8-13 m/s^3, most likely around 12"}
  vdv: {mean: 0.827, source: "Fig. 6.49: normal-like, mean 0.827"}
