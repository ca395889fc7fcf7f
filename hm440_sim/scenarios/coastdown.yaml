name: coastdown
description: >
  Closed-throttle coast-down in drive: from 4th at 10.5 m/s (38 km/h) with the throttle at idle, the
  TCU's schedule downshifts 4-3, 3-2 and 2-1 (power-off: the released elements ramp out, 4-3 and 2-1
  free-wheel onto their sprags, 3-2 applies B12 with the Table 6.1 PID); fast actuators (6.2).
# "Closed" throttle is 10 deg here, as before the engine had idle-speed control: the seed's engine
# (3.3) has no idle-air bypass and stalled below ~8 deg once the transmission free-wheels. The
# idle control (engine.idle_*) now holds it at 68 rad/s (650 rpm) with the throttle fully closed too.
duration: 82.0
model: {friction: woods, shaft: compliant, actuator: fast}
initial: {gear: "4", vehicle_speed: 10.5, omega_engine: 68.0, throttle: 10.0, air_fuel: 13.5,
          actuators: {c2: 1.0e6, c3: 1.0e6, c4: 1.0e6}}
driver:
  throttle: [[0, 10]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
tcu: {controller: pid, schedule: true}
