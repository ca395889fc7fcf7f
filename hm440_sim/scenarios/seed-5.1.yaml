name: seed-5.1
description: >
  Seed section 5.1 - classical friction (4.77) driven by torque capacity through a first-order
  filter, compliant drive shaft. Chapter-5 start, 1st engaged at once, upshifts 1-2, 2-3, 3-4
  started at 2.5, 6 and 14 s.
# Torque-capacity commands in N*m (Fig. 5.1 style); the capacity actuator filters them with
# hydraulics.capacity_time_constant. Calibrated by hand (sweeps of ramp times):
#  1-2: C2 ramps 0 -> 400 N*m over 2.0 s; C1's sprag over-runs by itself.
#  2-3: B12 drops to 120 N*m (just above what it holds in 2nd) and ramps to 0 over 0.9 s;
#       C3 ramps 0 -> 300 N*m over 2.5 s from 6.1 s; C1 is released at 6.0 s.
#  3-4: C4 ramps 0 -> 200 N*m over 3.5 s; C3's sprag over-runs.
# (slower ramps lengthen the shifts toward the seed's ~1 s; faster ones raise the jerk)
duration: 20.0
model: {friction: classical, shaft: compliant, actuator: capacity}
initial: {omega_engine: 60.0, throttle: 90.0, air_fuel: 13.5, vehicle_speed: 0.0, gear: N}
driver:
  throttle: [[0, 90]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
actuators:
  c1:  [[0, 400.0], [6.0, 400.0], [6.0, 0.0]]
  c2:  [[0, 0.0], [2.5, 0.0], [4.5, 400.0]]
  c3:  [[0, 0.0], [6.1, 0.0], [8.6, 300.0]]
  c4:  [[0, 0.0], [14.0, 0.0], [17.5, 200.0]]
  b12: [[0, 800.0], [6.0, 800.0], [6.0, 120.0], [6.9, 0.0]]
  br:  [[0, 0.0]]
shifts:
  - {t: 2.5, from: "1", to: "2"}
  - {t: 6.0, from: "2", to: "3"}
  - {t: 14.0, from: "3", to: "4"}
