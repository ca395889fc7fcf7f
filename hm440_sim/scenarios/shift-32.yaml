name: shift-32
description: >
  Chapter-6 closed loop, single 3-2 power-on (part throttle) down shift: steady state in 3rd at throttle 50.0 deg
  (engaged elements at holding pressure from t = 0), the shift commanded at 1.0 s once the
  drive-shaft oscillation of the start has died out; Table 6.1 PID by default (--controller open|pid).
duration: 2.5
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "3", vehicle_speed: 9.0, omega_engine: 172.0, throttle: 50.0, air_fuel: 13.5,
          actuators: {c2: 1.0e6, c3: 1.0e6}}
driver:
  throttle: [[0, 50.0]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
shifts:
  - {t: 1.0, from: "3", to: "2"}
tcu: {controller: pid, schedule: false}
