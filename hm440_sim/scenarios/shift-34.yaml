name: shift-34
description: >
  Chapter-6 closed loop, single 3-4 power-on (WOT) up shift: steady state in 3rd at throttle 90.0 deg
  (engaged elements at holding pressure from t = 0), the shift commanded at 1.0 s once the
  drive-shaft oscillation of the start has died out; Table 6.1 PID by default (--controller open|pid).
duration: 2.5
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "3", vehicle_speed: 13.5, omega_engine: 194.0, throttle: 90.0, air_fuel: 13.5,
          actuators: {c2: 1.0e6, c3: 1.0e6}}
driver:
  throttle: [[0, 90.0]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
shifts:
  - {t: 1.0, from: "3", to: "4"}
tcu: {controller: pid, schedule: false}
