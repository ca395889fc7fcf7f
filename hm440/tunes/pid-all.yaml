name: pid-all
description: >
  All six shifts' PID gains and plans at once over the friction spread of Table 6.5, each
  shift scored on its own scenario (the objective averages the six); the per-shift tunes
  (pid-1-2 ... pid-2-1) search the same space a shift at a time, far faster.
controller: pid
scenarios: [shift-12, shift-23, shift-34, shift-43, shift-32, shift-21]
shift: 1
gains:
  tcu.pid.1-2.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.1-2.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.1-2.gain_scale: {low: 0.001, high: 0.02, log: true}
  tcu.pid.1-2.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.1-2.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.1-2.duration: {low: 0.3, high: 0.6}
  tcu.pid.2-3.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.2-3.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.2-3.gain_scale: {low: 0.001, high: 0.009, log: true}
  tcu.pid.2-3.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.2-3.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.2-3.duration: {low: 0.3, high: 0.6}
  tcu.pid.3-4.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.3-4.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.3-4.gain_scale: {low: 0.01, high: 0.09, log: true}
  tcu.pid.3-4.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.3-4.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.3-4.duration: {low: 0.3, high: 0.6}
  tcu.pid.4-3.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.4-3.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.4-3.gain_scale: {low: 0.001, high: 0.009, log: true}
  tcu.pid.4-3.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.4-3.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.4-3.duration: {low: 0.25, high: 0.6}
  tcu.pid.4-3.hold_margin: {low: 0.0, high: 0.5}
  tcu.pid.3-2.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.3-2.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.3-2.gain_scale: {low: 0.333, high: 3, log: true}
  tcu.pid.3-2.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.3-2.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.3-2.duration: {low: 0.25, high: 0.6}
  tcu.pid.3-2.hold_margin: {low: 0.0, high: 0.5}
  tcu.pid.2-1.proportional_authority: {low: 0.3, high: 100, log: true}
  tcu.pid.2-1.integral_authority: {low: 0.3, high: 300, log: true}
  tcu.pid.2-1.gain_scale: {low: 5e-06, high: 4.5e-05, log: true}
  tcu.pid.2-1.plan_slow_error: {low: 0.0, high: 5.0}
  tcu.pid.2-1.plan_hold_error: {low: 6.0, high: 40.0}
  tcu.pid.2-1.duration: {low: 0.25, high: 0.6}
  tcu.pid.2-1.hold_margin: {low: 0.0, high: 0.5}
samples: {study: seed-6.2, runs: 32, seed: 1, nominal: true}
objective:
  terms:
    - {metric: map, statistic: mean, weight: 1.0}
    - {metric: peak_jerk, statistic: p95, weight: 0.005}
    - {metric: duration_s, statistic: mean, weight: 0.05}
  incomplete_penalty: 0.05
trials: 300
seed: 7
holdout: {runs: 1000, seed: 620}
