name: shift-12
description: >
  Chapter-6 closed loop, single 1-2 power-on (WOT) up shift: steady state in 1st at throttle 90.0 deg
  (engaged elements at holding pressure from t = 0), the shift commanded at 1.0 s once the
  drive-shaft oscillation of the start has died out; Table 6.1 PID by default (--controller open|pid).
duration: 2.5
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "1", vehicle_speed: 3.0, omega_engine: 198.0, throttle: 90.0, air_fuel: 13.5,
          actuators: {c1: 1.0e6, b12: 1.0e6}}
driver:
  throttle: [[0, 90.0]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
shifts:
  - {t: 1.0, from: "1", to: "2"}
tcu: {controller: pid, schedule: false}
