name: shift-23
description: >
  Chapter-6 closed loop, single 2-3 power-on (WOT) up shift: steady state in 2nd at throttle 90.0 deg
  (engaged elements at holding pressure from t = 0), the shift commanded at 1.0 s once the
  drive-shaft oscillation of the start has died out; Table 6.1 PID by default (--controller open|pid).
duration: 2.5
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "2", vehicle_speed: 8.0, omega_engine: 194.0, throttle: 90.0, air_fuel: 13.5,
          actuators: {c1: 1.0e6, c2: 1.0e6, b12: 1.0e6}}
driver:
  throttle: [[0, 90.0]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
shifts:
  - {t: 1.0, from: "2", to: "3"}
tcu: {controller: pid, schedule: false}
