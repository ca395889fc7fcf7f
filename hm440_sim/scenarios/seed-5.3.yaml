name: seed-5.3
description: >
  Seed section 5.3: Woods friction, spool-valve hydraulics, compliant drive shaft.
  Chapter-5 start (engine 60 rad/s, throttle 90 deg, A/F 13.5, neutral, car at rest),
  1st engaged at once, upshifts 1-2, 2-3, 3-4 started at 2.5, 6 and 14 s.
duration: 20.0
model: {friction: woods, shaft: compliant, actuator: valve}
initial: {omega_engine: 60.0, throttle: 90.0, air_fuel: 13.5, vehicle_speed: 0.0, gear: N}
driver:
  throttle: [[0, 90]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
actuators:
  c1:  [[0, 1.0], [6.0, 1.0], [6.0, -1.0]]
  c2:  [[0, 0.0], [2.5, 0.0], [2.5, 0.3]]
  c3:  [[0, 0.0], [6.1, 0.0], [6.1, 0.3]]
  c4:  [[0, 0.0], [14.0, 0.0], [14.0, 0.3]]
  b12: [[0, 1.0], [6.0, 1.0], [6.0, -0.3]]
  br:  [[0, 0.0]]
shifts:
  - {t: 2.5, from: "1", to: "2"}
  - {t: 6.0, from: "2", to: "3"}
  - {t: 14.0, from: "3", to: "4"}
