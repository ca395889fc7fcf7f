name: tieup-2-3
description: >
  Mistimed 2-3 swap (seed Fig. 1.6, "tie-up"): as seed-5.3, but C3 is applied hard at 6.0 s while B12 stays fully applied until 6.7 s, so both hold against each other and the output torque collapses.
# C3 full apply (u = 1) from 6.0 s; B12 held at line pressure until 6.7 s, then dumped.
duration: 9.0
model: {friction: woods, shaft: compliant, actuator: valve}
# 'Immediate engagement of 1st': C1 and B12 start filled to the touch point (return
# spring stroked), so their pressure builds from t = 0 instead of after a 0.36 s fill.
initial: {omega_engine: 60.0, throttle: 90.0, air_fuel: 13.5, vehicle_speed: 0.0, gear: N, prefilled: [c1, b12]}
driver:
  throttle: [[0, 90]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
actuators:
  c1:  [[0, 1.0], [6.0, 1.0], [6.0, -1.0]]
  c2:  [[0, 0.0], [2.5, 0.0], [2.5, 1.0], [2.8, 1.0], [2.8, 0.3]]
  c3:  [[0, 0.0], [6.0, 0.0], [6.0, 1.0]]
  c4:  [[0, 0.0]]
  b12: [[0, 1.0], [6.7, 1.0], [6.7, -1.0]]
  br:  [[0, 0.0]]
shifts:
  - {t: 2.5, from: "1", to: "2"}
  - {t: 6.0, from: "2", to: "3"}
