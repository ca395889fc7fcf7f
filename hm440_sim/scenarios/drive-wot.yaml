name: drive-wot
description: >
  Chapter-6 closed loop, full upshift sequence: the chapter-5 start (engine 60 rad/s, throttle 90 deg,
  A/F 13.5, neutral, car at rest), 1st engaged at once, then the TCU's schedule shifts 1-2, 2-3 and 3-4
  (near 2.5, 6 and 14 s, as Fig. 5.3) with the Table 6.1 PID controllers; fast actuators (6.2).
duration: 20.0
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {omega_engine: 60.0, throttle: 90.0, air_fuel: 13.5, vehicle_speed: 0.0, gear: N}
driver:
  throttle: [[0, 90]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
# N -> 1 at once ("immediate engagement of 1st", chapter 5); the schedule does the rest.
shifts:
  - {t: 0.0, from: N, to: "1"}
tcu: {controller: pid, schedule: true}
