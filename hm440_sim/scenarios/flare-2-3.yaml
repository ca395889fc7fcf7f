name: flare-2-3
description: >
  Mistimed 2-3 swap (seed Fig. 1.6, "flare"): as seed-5.3, but B12 is exhausted at once at 6.0 s and C3 fills only from 6.4 s, so for a while neither holds and the turbine and engine race up.
# B12 dumped (u = -1) at 6.0 s; C3 starts filling 0.4 s late with a fast apply.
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
  c3:  [[0, 0.0], [6.4, 0.0], [6.4, 1.0]]
  c4:  [[0, 0.0]]
  b12: [[0, 1.0], [6.0, 1.0], [6.0, -1.0]]
  br:  [[0, 0.0]]
shifts:
  - {t: 2.5, from: "1", to: "2"}
  - {t: 6.0, from: "2", to: "3"}
