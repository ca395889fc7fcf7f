name: pid-1-2
description: >
  The seed's section 6.2 made a design problem (its future work, 7.2): the PID 1-2 upshift's
  gains and plan tuned on shift quality over the friction spread of Table 6.5 (A, B, C on the
  plant), scored on held-out samples of the same spread.
controller: pid
scenarios: shift-12
shift: 1
gains:
  tcu.pid.1-2.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.1-2.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.1-2.gain_scale: {low: 0.001, high: 0.02, log: true}         # K_D's scale: the derivative loop
  tcu.pid.1-2.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.1-2.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.1-2.duration: {low: 0.3, high: 0.6}
samples: {study: seed-6.2, runs: 64, seed: 1, nominal: true}
objective:
  terms:
    - {metric: map, statistic: mean, weight: 1.0}
    - {metric: peak_jerk, statistic: p95, weight: 0.005}
    - {metric: duration_s, statistic: mean, weight: 0.05}
  incomplete_penalty: 0.05
trials: 200
seed: 7
holdout: {runs: 1000, seed: 620}
