name: pid-3-2
description: >
  The PID 3-2 shift's gains and plan tuned on shift quality over the friction spread of
  Table 6.5 (A, B, C on the plant), as pid-1-2 does for the seed's section 6.2.
controller: pid
scenarios: shift-32
shift: 1
gains:
  tcu.pid.3-2.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.3-2.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.3-2.gain_scale: {low: 0.333, high: 3, log: true}
  tcu.pid.3-2.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.3-2.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.3-2.duration: {low: 0.25, high: 0.6}
  tcu.pid.3-2.hold_margin: {low: 0.0, high: 0.5}
samples: {study: seed-6.2, runs: 32, seed: 1, nominal: true}
objective:
  terms:
    - {metric: map, statistic: mean, weight: 1.0}
    - {metric: peak_jerk, statistic: p95, weight: 0.005}
    - {metric: duration_s, statistic: mean, weight: 0.05}
  incomplete_penalty: 0.05
trials: 100
seed: 7
holdout: {runs: 1000, seed: 620}
