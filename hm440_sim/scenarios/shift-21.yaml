name: shift-21
description: >
  Chapter-6 closed loop, single 2-1 power-on (part throttle) down shift: steady state in 2nd at throttle 50.0 deg
  (engaged elements at holding pressure from t = 0), the shift commanded at 1.0 s once the
  drive-shaft oscillation of the start has died out; Table 6.1 PID by default (--controller open|pid).
duration: 2.5
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "2", vehicle_speed: 4.5, omega_engine: 169.0, throttle: 50.0, air_fuel: 13.5,
          actuators: {c1: 1.0e6, c2: 1.0e6, b12: 1.0e6}}
driver:
  throttle: [[0, 50.0]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
shifts:
  - {t: 1.0, from: "2", to: "1"}
tcu: {controller: pid, schedule: false}
