name: beyond-seed
description: >
  Past the seed: open loop, PID and sliding-mode control on the kalman estimator's torques on the
  1-2 upshift when the friction law (Table 6.5), the vehicle's mass (+-20 %), the road grade
  (+-6 %), the line pressure (up to 15 % low) and the valves' time constant (x0.5-2) vary on the
  plant; every TCU and the estimator keep their nominal belief.
scenarios: shift-12
controllers: [open, pid, smc@kalman]
runs: 500
seed: 7
sampling: latin_hypercube
shift: 1
parameters:
  friction.mu_a: {distribution: normal, mean: 0.0631, sd: 0.01, source: "Table 6.5 A"}
  friction.mu_b: {distribution: normal, mean: 0.0504, sd: 0.01, source: "Table 6.5 B"}
  friction.mu_c: {distribution: truncated_normal, mean: 0.033, sd: 0.01, low: 0.0, source: "Table 6.5 C, cut at 0 (a C below 0 is no friction law)"}
  driveline.mass_vehicle: {distribution: uniform, low: 0.8, high: 1.2, relative: true, source: "assumed: an empty to a loaded car, +-20 % of Table 3.2 m_V"}
  driveline.road_grade: {distribution: uniform, low: -0.06, high: 0.06, source: "assumed: +-6 % grades (rad), a motorway's steepest"}
  hydraulics.line_pressure: {distribution: uniform, low: 0.85, high: 1.0, relative: true, source: "assumed: a regulator that sags up to 15 % (above 1000.4 kPa the piston would pass its stroke, hydraulics.py)"}
  hydraulics.fast_time_constant: {distribution: lognormal, median: 0.02, sigma_log: 0.35, source: "assumed: the valve's tau (6.2) from a half to twice 20 ms (2 sigma)"}
metrics: [duration_s, oncoming_torque_peak, peak_jerk, vdv, map, output_torque_overshoot_pct]
overlay_runs: 40
