name: seed-5.3
description: >
  Seed section 5.3 - Woods friction, spool-valve hydraulics (4.71-4.76), compliant drive shaft.
  Chapter-5 start (engine 60 rad/s, throttle 90 deg, A/F 13.5, neutral, car at rest),
  1st engaged at once, upshifts 1-2, 2-3, 3-4 started at 2.5, 6 and 14 s.
# Valve openings u in [-1, 1] (Fig. 4.25 style), calibrated by hand as the seed did
# (sweeps of fill time and ramp opening, picking shifts of ~1 s with the smallest jerk):
#  1-2: C2 fills at u = 1 for 0.30 s (return-spring stroke), then u = 0.3 ramps its
#       pressure; C1's sprag over-runs by itself.
#  2-3: swap. B12 bleeds at u = -0.3 from 6.0 s (exhausted at u = -1 once C3 holds, 7.1 s); C3 fills from 6.2 s (0.30 s at
#       u = 1, then u = 0.3). C1 is exhausted at 6.0 s (it free-wheels in 2nd and must
#       be off before 4th, where its sprag would drive sun-1).
#  3-4: C4 fills from 14.0 s (0.34 s at u = 1, then u = 0.1); C3's sprag over-runs.
duration: 20.0
model: {friction: woods, shaft: compliant, actuator: valve}
# 'Immediate engagement of 1st': C1 and B12 start filled to the touch point (return
# spring stroked), so their pressure builds from t = 0 instead of after a 0.36 s fill.
initial: {omega_engine: 60.0, throttle: 90.0, air_fuel: 13.5, vehicle_speed: 0.0, gear: N, prefilled: [c1, b12]}
driver:
  throttle: [[0, 90]]
  air_fuel: [[0, 13.5]]
  spark: [[0, 0]]
actuators:
  c1:  [[0, 1.0], [6.0, 1.0], [6.0, -1.0]]
  c2:  [[0, 0.0], [2.5, 0.0], [2.5, 1.0], [2.8, 1.0], [2.8, 0.3]]
  c3:  [[0, 0.0], [6.2, 0.0], [6.2, 1.0], [6.5, 1.0], [6.5, 0.3]]
  c4:  [[0, 0.0], [14.0, 0.0], [14.0, 1.0], [14.34, 1.0], [14.34, 0.1]]
  b12: [[0, 1.0], [6.0, 1.0], [6.0, -0.3], [7.1, -0.3], [7.1, -1.0]]
  br:  [[0, 0.0]]
shifts:
  - {t: 2.5, from: "1", to: "2"}
  - {t: 6.0, from: "2", to: "3"}
  - {t: 14.0, from: "3", to: "4"}
