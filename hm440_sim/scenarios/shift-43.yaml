name: shift-43
description: >
  Chapter-6 closed loop, single 4-3 power-on (part throttle) down shift: steady state in 4th at throttle 50.0 deg
  (engaged elements at holding pressure from t = 0), the shift commanded at 1.0 s once the
  drive-shaft oscillation of the start has died out; Table 6.1 PID by default (--controller open|pid).
duration: 2.5
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "4", vehicle_speed: 14.0, omega_engine: 173.0, throttle: 50.0, air_fuel: 13.5,
          actuators: {c2: 1.0e6, c3: 1.0e6, c4: 1.0e6}}
driver:
  throttle: [[0, 50.0]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
shifts:
  - {t: 1.0, from: "4", to: "3"}
tcu: {controller: pid, schedule: false}
