# hm440 plant parameters: every number the physics uses, with its unit and source.
#
# Source codes: "Table 3.1" etc. are the seed dissertation (Samanuhut 2011,
# ../shared/seed); "(3.8)" is a seed equation. "assumed: ..." marks a value the
# seed does not give, with the reason it was chosen (see docs/model.md).
# Angles inside curve fits are in degrees because the seed's fits are (see
# engine.throttle_*): everything else is SI.
#
# range: [low, high] bounds every number of a leaf, in the leaf's own unit, both ends
# included (null: unbounded on that side); for a list it bounds each element, and a list
# of rows (the open-loop profiles, unit "[s, Pa]") has one [low, high] per column. Each
# number is checked when the file is loaded, and each --set, --set-belief and study
# sample against the range of the leaf it replaces: a value outside is one line naming
# the file (or the override) and the field, exit 2 (in a study, a run with status
# invalid). The ranges are physical: what a car's engine, converter, gear set, clutches,
# hydraulics and driveline can be (an engine's inertia 0.01-2 kg*m^2, a friction
# coefficient in [0, 1], a line pressure up to 3 MPa, a valve's time constant 1 ms to
# 1 s), not this car's tolerances. Where nothing physical bounds a value (a curve fit's
# coefficient, a controller's gain, an estimator's tuning) the range spans about two
# decades either side of the value, said so at the section. A low end of 0 is where the
# model takes 0 (off, none, neglected); what it cannot take at 0 (a mass, an inertia, a
# step) has a positive one. A file of your own whose leaf has no range takes this file's
# range for the same dotted name (if the unit is the same); a number this file does not
# have needs its own.

engine:
  max_air_flow:            {value: 0.1843,   unit: kg/s, range: [0.01, 1],  source: "Table 3.1 MAX"}
  pressure_atmospheric:    {value: 101300.0, unit: Pa, range: [50000, 1.1e+5],    source: "Table 3.1 P_atm"}
  temperature_manifold:    {value: 300.0,    unit: K, range: [230, 400],     source: "Table 3.1 T_m"}
  volume_manifold:         {value: 0.0027,   unit: m^3, range: [3.0e-4, 0.02],   source: "Table 3.1 V_m"}
  gas_constant_air:        {value: 286.0,    unit: J/(kg*K), range: [280, 295], source: "Table 3.1 R"}
  displacement:            {value: 0.0038,   unit: m^3, range: [5.0e-4, 0.01],   source: "Table 3.1 V_e"}
  fuel_time_constant:      {value: 0.05,     unit: s, range: [0.001, 2],     source: "Table 3.1 tau_f"}
  inertia_engine:          {value: 0.087,    unit: kg*m^2, range: [0.01, 2], source: "Table 3.1 I_e"}
  inertia_pump:            {value: 0.058,    unit: kg*m^2, range: [0.005, 1], source: "Table 3.1 I_p (lumped with the engine, 3.11)"}
  torque_constant:         {value: 498636.0, unit: J/kg, range: [1.0e+5, 3.0e+6],  source: "Table 3.1 c_T (T_i = c_T * m_dot_ao / omega_e, 3.13)"}
  throttle_gain:           {value: 1.14459,  unit: deg/deg, range: [0.1, 10], source: "(3.3) TC = 1 - cos(1.14459*alpha - 1.06), argument in degrees"}
  throttle_offset:         {value: 1.06,     unit: deg, range: [-10, 10],   source: "(3.3)"}
  throttle_full_open:      {value: 79.46,    unit: deg, range: [10, 90],   source: "(3.3) TC = 1 above this angle"}
  pressure_ratio_gain:     {value: 9.0,      unit: "1", range: [0.9, 90],   source: "(3.4) PRI = 1 - exp(9*(P_m/P_atm - 1))"}
  # (3.8) eta_vol = (a1*w + a0)*m_a^2 + (b1*w + b0)*m_a + (c1*w + c0), m_a in kg, w in rad/s;
  # fit coefficients: no physical bound, ranges of either sign up to 100x the seed's magnitude
  volumetric_a1:           {value: 24.5,     unit: 1/(kg^2*rad/s), range: [-2450, 2450], source: "(3.8)"}
  volumetric_a0:           {value: -31000.0, unit: 1/kg^2, range: [-3.1e+6, 3.1e+6], source: "(3.8)"}
  volumetric_b1:           {value: -0.167,   unit: 1/(kg*rad/s), range: [-16.7, 16.7], source: "(3.8)"}
  volumetric_b0:           {value: 222.0,    unit: 1/kg, range: [-22200, 22200],  source: "(3.8)"}
  volumetric_c1:           {value: 8.1e-4,   unit: 1/(rad/s), range: [-0.081, 0.081], source: "(3.8)"}
  volumetric_c0:           {value: 0.352,    unit: "1", range: [-35.2, 35.2],   source: "(3.8)"}
  friction_viscous:        {value: 0.1056,   unit: N*m/(rad/s), range: [0, 1], source: "(3.12) T_f = 0.1056*w + 15.10"}
  friction_static:         {value: 15.10,    unit: N*m, range: [0, 200],   source: "(3.12)"}
  air_fuel_best:           {value: 13.5,     unit: "1", range: [8, 18],   source: "(3.14) AFI = cos(7.3834*(A/F - 13.5)), argument in degrees"}
  air_fuel_gain:           {value: 7.3834,   unit: deg, range: [0.5, 50],   source: "(3.14)"}
  spark_exponent:          {value: 2.875,    unit: "1", range: [0.5, 10],   source: "(3.15) SI = cos(SA - MBT)^2.875, angle in degrees"}
  delay_intake_to_torque:  {value: 5.48,     unit: rad, range: [0.5, 12.57],   source: "(3.16) dt_it = 5.48 / omega_e"}
  delay_spark_to_torque:   {value: 1.30,     unit: rad, range: [0.05, 3.15],   source: "(3.17) dt_st = 1.30 / omega_e"}
  omega_min_for_delay:     {value: 5.0,      unit: rad/s, range: [0.1, 50], source: "assumed: caps the delays (3.16-3.17) at 1.1 s so a stalling engine keeps a finite history"}
  # engine protection the ECU gives (not in the seed's model): idle-speed control and a rev limiter;
  # the PI gains' ranges: no physical bound, 0 (off) to 100x the value
  idle_speed:              {value: 68.0,     unit: rad/s, range: [40, 160], source: "assumed: 650 rpm, a warm 3.8 L V6's idle in drive; the schedule's closed-throttle lines keep the turbine above it"}
  idle_bypass_base:        {value: 0.02,     unit: "1", range: [0, 1],   source: "assumed: bypass opening at idle speed with the integrator empty (fraction of the throttle's full area), about what the engine needs to idle, so the PI only trims; with k_p it closes above 108 rad/s (a dashpot)"}
  idle_bypass_gain:        {value: 0.0005,   unit: 1/(rad/s), range: [0, 0.05], source: "assumed: proportional gain of the PI idle-speed control, bypass opening (fraction of the throttle's full area) per rad/s below idle_speed; with the integral gain tuned (sweep in docs/reliability.md) for no hunting: closed throttle in neutral from 150 rad/s settles at 68.0 rad/s within 0.02 rad/s, dipping to 56.5; coasting in 4th holds 67.8"}
  idle_bypass_integral_gain: {value: 0.0005, unit: 1/rad, range: [0, 0.05], source: "assumed: integral gain of the PI idle-speed control (removes the droop); twice it hunts (6.8 rad/s peak to peak in neutral)"}
  idle_bypass_max:         {value: 0.08,     unit: "1", range: [0, 1],   source: "assumed: the bypass's full opening, fraction of the throttle's full area (about twice what idle needs)"}
  rev_limit_start:         {value: 550.0,    unit: rad/s, range: [200, 1000], source: "assumed: 5250 rpm, fuel injection starts to be cut (a soft rev limiter)"}
  rev_limit:               {value: 580.0,    unit: rad/s, range: [200, 1000], source: "assumed: 5540 rpm, injection fully cut; a 3.8 L V6's red line is ~5500-5800 rpm (the seed's engine free-revs to ~600 rad/s)"}

converter:
  # (3.18) converter mode, speed ratio below ratio_coupling:
  #   T_p = p_ee*we^2 + p_et*we*wt + p_tt*wt^2 ; T_t = t_ee*we^2 + t_et*we*wt + t_tt*wt^2
  # Ranges of these fit terms: either sign, within +-0.1 N*m/(rad/s)^2 (3x the largest;
  # a car converter's capacity factor T/w^2 at stall is 1e-3 to 1e-2).
  pump_ee:     {value: 3.4325e-3,  unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.18)"}
  pump_et:     {value: 2.2210e-3,  unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.18)"}
  pump_tt:     {value: -4.6041e-3, unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.18)"}
  turbine_ee:  {value: 5.7656e-3,  unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.18)"}
  turbine_et:  {value: 0.3107e-3,  unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.18)"}
  turbine_tt:  {value: -5.4323e-3, unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.18)"}
  # (3.19) coupling mode: T_p = T_t = c_ee*we^2 + c_et*we*wt + c_tt*wt^2
  coupling_ee: {value: -6.7644e-3, unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.19)"}
  coupling_et: {value: 32.0084e-3, unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.19)"}
  coupling_tt: {value: -25.2441e-3, unit: N*m/(rad/s)^2, range: [-0.1, 0.1], source: "(3.19)"}
  ratio_coupling: {value: 0.9, unit: "1", range: [0.5, 1], source: "(3.18)-(3.19) mode boundary w_t/w_p = 0.9"}
  inertia_turbine: {value: 0.05623, unit: kg*m^2, range: [0.005, 1], source: "Table 3.1 I_t (turbine-chain lumped)"}

gearset:
  teeth_sun1:    {value: 26, unit: "1", range: [10, 200], source: "Table 4.2 N_S1"}
  teeth_ring1:   {value: 62, unit: "1", range: [10, 200], source: "Table 4.2 N_R1"}
  teeth_pinion1: {value: 18, unit: "1", range: [10, 200], source: "Table 4.2 N_P1"}
  teeth_sun2:    {value: 42, unit: "1", range: [10, 200], source: "Table 4.2 N_S2"}
  teeth_ring2:   {value: 74, unit: "1", range: [10, 200], source: "Table 4.2 N_R2"}
  teeth_pinion2: {value: 16, unit: "1", range: [10, 200], source: "Table 4.2 N_P2"}
  radius_sun1:    {value: 0.019786, unit: m, range: [0.005, 0.2], source: "Table 4.2 R_S1"}
  radius_ring1:   {value: 0.047182, unit: m, range: [0.005, 0.2], source: "Table 4.2 R_R1"}
  radius_pinion1: {value: 0.013698, unit: m, range: [0.005, 0.2], source: "Table 4.2 R_P1"}
  radius_sun2:    {value: 0.031962, unit: m, range: [0.005, 0.2], source: "Table 4.2 R_S2"}
  radius_ring2:   {value: 0.056314, unit: m, range: [0.005, 0.2], source: "Table 4.2 R_R2"}
  radius_pinion2: {value: 0.012176, unit: m, range: [0.005, 0.2], source: "Table 4.2 R_P2"}
  inertia_sun1:            {value: 0.00102,   unit: kg*m^2, range: [1.0e-5, 0.5], source: "Table 4.2 I_S1"}
  inertia_sun2:            {value: 0.00452,   unit: kg*m^2, range: [1.0e-5, 0.5], source: "Table 4.2 I_S2"}
  inertia_carrier1_ring2:  {value: 0.00902,   unit: kg*m^2, range: [1.0e-5, 0.5], source: "Table 4.2 I_C1R2"}
  inertia_carrier2_ring1:  {value: 0.005806,  unit: kg*m^2, range: [1.0e-5, 0.5], source: "Table 4.2 I_C2R1"}
  inertia_pinion1:         {value: 6.7295e-6, unit: kg*m^2, range: [0, 0.001], source: "Table 4.2 I_P1"}
  inertia_pinion2:         {value: 4.7637e-6, unit: kg*m^2, range: [0, 0.001], source: "Table 4.2 I_P2"}
  mass_pinion1:  {value: 0.060967, unit: kg, range: [0, 1], source: "Table 4.2 m_P1"}
  mass_pinion2:  {value: 0.053199, unit: kg, range: [0, 1], source: "Table 4.2 m_P2"}
  count_pinion1: {value: 4, unit: "1", range: [2, 10], source: "Table 4.2 n_1"}
  count_pinion2: {value: 4, unit: "1", range: [2, 10], source: "Table 4.2 n_2"}
  radius_tolerance: {value: 1.0e-3, unit: "1", range: [1.0e-6, 0.05], source: "assumed: relative mismatch allowed between radii and tooth counts (Table 4.2 radii are tooth counts times a 1.522 mm module, rounded)"}

friction:
  # Stribeck-type friction coefficient mu = A + B*exp(-C*|dw|) (6.11), nominal values.
  mu_a: {value: 0.0631, unit: "1", range: [0, 1],     source: "(6.11) A"}
  mu_b: {value: 0.0504, unit: "1", range: [0, 1],     source: "(6.11) B"}
  mu_c: {value: 0.033,  unit: s/rad, range: [0, 10],   source: "(6.11) C"}
  capture_tolerance: {value: 1.0e-3, unit: rad/s, range: [1.0e-6, 1], source: "section 4.5 dw_tol; 0.001 rad/s as the seed's classical model (4.77)"}
  # Elements in the order C1 C2 C3 C4 B12 BR. kind: clutch (two-way), sprag_positive
  # (one-way, carries T >= 0 only), sprag_negative (T <= 0 only), band.
  # radius: effective plate radius (clutch) or drum radius (band); surfaces: n in (4.79);
  # wrap_angle: band wrap alpha in (4.79); energizing: sign of the torque direction
  # in which the band self-energizes (capacity e^{mu*alpha}-1); the other direction
  # has (1 - e^{-mu*alpha}).
  elements:
    c1:
      connects: {value: [turbine, sun1], unit: "-", source: "(4.102) dw = w_t - w_S1"}
      kind:    {value: sprag_positive, unit: "-", source: "section 4.8 (4.103): C1 is one-way, T_cap- = 0"}
      radius:  {value: 0.07, unit: m, range: [0.02, 0.3], source: "assumed: r*n = 0.42 m gives 454 N*m at 1000 kPa, 1.9x the stall turbine torque C1 carries in 1st (DESIGN.md section 3)"}
      surfaces: {value: 6, unit: "1", range: [1, 20], source: "assumed: with radius, see above"}
      area:    {value: 9.5411e-3, unit: m^2, range: [5.0e-4, 0.05], source: "Table 4.3 A_C (one actuator size for every element: assumed)"}
    c2:
      connects: {value: [turbine, carrier1_ring2], unit: "-", source: "(4.106) dw = w_t - w_C1R2"}
      kind:    {value: clutch, unit: "-", source: "section 4.8 (4.107): two-way"}
      radius:  {value: 0.07, unit: m, range: [0.02, 0.3], source: "assumed: r*n = 0.42 m; chapter 6 builds ~400 kPa in the torque phase and locks near 1000 kPa, peak C2 torque ~145 N*m (DESIGN.md section 3)"}
      surfaces: {value: 6, unit: "1", range: [1, 20], source: "assumed: with radius"}
      area:    {value: 9.5411e-3, unit: m^2, range: [5.0e-4, 0.05], source: "Table 4.3 A_C"}
    c3:
      connects: {value: [turbine, sun1], unit: "-", source: "(4.110) dw = w_t - w_S1"}
      kind:    {value: sprag_negative, unit: "-", source: "section 4.8 (4.111): C3 is one-way, T_cap+ = 0"}
      radius:  {value: 0.07, unit: m, range: [0.02, 0.3], source: "assumed: same pack as C1/C2"}
      surfaces: {value: 6, unit: "1", range: [1, 20], source: "assumed: same pack as C1/C2"}
      area:    {value: 9.5411e-3, unit: m^2, range: [5.0e-4, 0.05], source: "Table 4.3 A_C"}
    c4:
      connects: {value: [case, sun1], unit: "-", source: "(4.114) dw = -w_S1"}
      kind:    {value: clutch, unit: "-", source: "section 4.8 (4.115): two-way"}
      radius:  {value: 0.07, unit: m, range: [0.02, 0.3], source: "assumed: holds the sun-1 reaction (0.295 x turbine torque) in 4th at ~150 kPa, matching the 140-300 kPa of chapter 6"}
      surfaces: {value: 6, unit: "1", range: [1, 20], source: "assumed: with radius"}
      area:    {value: 9.5411e-3, unit: m^2, range: [5.0e-4, 0.05], source: "Table 4.3 A_C"}
    b12:
      connects: {value: [case, sun2], unit: "-", source: "(4.117) dw = -w_S2"}
      kind:    {value: band, unit: "-", source: "section 4.8 (4.118) and (4.79)"}
      radius:  {value: 0.09, unit: m, range: [0.02, 0.3], source: "assumed: drum radius (DESIGN.md section 3); 817 N*m energizing at 1000 kPa vs ~450 N*m sun-2 reaction at stall in 1st"}
      surfaces: {value: 1, unit: "1", range: [1, 20], source: "assumed: a band has one friction surface, n = 1 in (4.79)"}
      area:    {value: 9.5411e-3, unit: m^2, range: [5.0e-4, 0.05], source: "Table 4.3 A_C"}
      wrap_angle: {value: 5.9, unit: rad, range: [1, 12.57], source: "assumed: 340 deg wrap (DESIGN.md section 3)"}
      energizing: {value: 1, unit: "1", range: [-1, 1], source: "assumed: band anchored so the drive reaction on sun-2 (T > 0 with dw = -w_S2, 4.117) self-energizes"}
    br:
      connects: {value: [case, carrier1_ring2], unit: "-", source: "(4.70): B_R acts on carrier-1/ring-2; dw = -w_C1R2 by analogy with (4.117)"}
      kind:    {value: band, unit: "-", source: "(4.70) B_R holds carrier-1/ring-2; modelled like B12"}
      radius:  {value: 0.12, unit: m, range: [0.02, 0.3], source: "assumed: the reverse reaction on carrier-1 is 3.39x turbine torque (~780 N*m at stall); 0.12 m gives 1090 N*m at 1000 kPa"}
      surfaces: {value: 1, unit: "1", range: [1, 20], source: "assumed: band, n = 1"}
      area:    {value: 9.5411e-3, unit: m^2, range: [5.0e-4, 0.05], source: "Table 4.3 A_C"}
      wrap_angle: {value: 5.9, unit: rad, range: [1, 12.57], source: "assumed: as B12"}
      energizing: {value: -1, unit: "1", range: [-1, 1], source: "assumed: the reverse-gear reaction on carrier-1 is negative (dw = -w_C1R2)"}

hydraulics:
  # Spool valve, orifice, return spring and wave spring (4.71-4.76, Table 4.3).
  return_spring_rate:   {value: 111400.0,  unit: N/m, range: [1000, 1.0e+7],  source: "Table 4.3 k_C"}
  return_spring_stroke: {value: 2.941e-3,  unit: m, range: [1.0e-4, 0.02],    source: "Table 4.3 x_Cstk"}
  stroke_max:           {value: 4.611e-3,  unit: m, range: [1.0e-4, 0.02],    source: "Table 4.3 x_Cmax"}
  wave_spring_rate:     {value: 5408.0e3,  unit: N/m, range: [10000, 1.0e+8],  source: "Table 4.3 k_w"}
  orifice_area:         {value: 2.6273e-6, unit: m^2, range: [1.0e-8, 1.0e-4],  source: "Table 4.3 A_v^o"}
  fluid_density:        {value: 840.0,     unit: kg/m^3, range: [700, 1000], source: "Table 4.3 rho"}
  discharge_coefficient: {value: 0.61,     unit: "1", range: [0.1, 1],  source: "Table 4.3 C_d"}
  line_pressure:        {value: 1.0e6,     unit: Pa, range: [1.0e+5, 3.0e+6],   source: "assumed: Table 4.3 prints 100 kPa, but the seed's own clutch pressures reach ~1000 kPa and the wave spring is fully compressed (x_Cmax) at 1000.4 kPa, so 1000 kPa is the value the figures imply"}
  reservoir_pressure:   {value: 0.0,       unit: Pa, range: [0, 2.0e+5],   source: "(4.72) P_r, gauge pressure of the sump"}
  laminar_pressure:     {value: 2000.0,    unit: Pa, range: [10, 1.0e+5],   source: "assumed: orifice flow becomes laminar (linear in dP) below this pressure drop; removes the infinite conductance of sqrt(dP) at dP = 0"}
  fast_time_constant:   {value: 0.02,      unit: s, range: [0.001, 1],    source: "(6.2) chapter-6 fast actuator tau"}
  capacity_time_constant: {value: 0.02,    unit: s, range: [0.001, 1],    source: "assumed: section 5.1 uses 'only a first-order filter' on torque capacity without a value; the chapter-6 actuator's tau is used"}

driveline:
  shaft_stiffness:  {value: 6742.0, unit: N*m/rad, range: [500, 1.0e+6], source: "Table 3.2 k"}
  mass_vehicle:     {value: 1644.0, unit: kg, range: [500, 5000],      source: "Table 3.2 m_V"}
  mass_load:        {value: 125.0,  unit: kg, range: [0, 1500],      source: "Table 3.2 m_l"}
  wheel_radius:     {value: 0.31,   unit: m, range: [0.2, 0.6],       source: "Table 3.2 r"}
  final_drive_ratio: {value: 2.84,  unit: "1", range: [1.5, 6],     source: "Table 3.2 R_FD"}
  road_load_constant:  {value: 158.2,    unit: N, range: [0, 2000],          source: "(3.27) T_L = (158.2 + 4.479e-2*V_kmh^2)*r"}
  road_load_quadratic: {value: 4.479e-2, unit: N/(km/h)^2, range: [0, 0.5], source: "(3.27)"}
  road_grade:       {value: 0.0,    unit: rad, range: [-0.35, 0.35],     source: "assumed: a level road, as (3.27) has no grade term; > 0 uphill (robustness studies vary it)"}
  gravity:          {value: 9.80665, unit: m/s^2, range: [9.76, 9.84],  source: "standard gravity (ISO 80000-3)"}

link:
  # The command link from the TCU to the plant's actuators: without a command through it
  # (an injected fault: command_outage, command_loss; hm440_sim/faults.py) the plant's
  # fail-safe releases every element (neutral: no tie-up, the car coasts).
  command_timeout:  {value: 1.0, unit: s, range: [0.01, 60],  source: "assumed: simulated time without a command before the fail-safe; a TCU runs its loop every few ms, so 1 s of silence is a dead TCU, not a slow one. The realtime plant's default wall-clock timeout (command_timeout_s) too"}

sensors:
  # The member-speed sensors the TCU and the observer read (hm440_sim/sensors.py); the seed
  # measures exactly, so all three are off by default. For estimator studies, e.g. noise
  # 0.05 rad/s, resolution 0.1 rad/s, lag 2 ms.
  speed_noise_sd:   {value: 0.0, unit: rad/s, range: [0, 10], source: "assumed: 0, the seed's exact speeds; a Hall or VR sensor on a 60-tooth wheel counted over 1 ms sees ~0.05 rad/s of jitter"}
  speed_resolution: {value: 0.0, unit: rad/s, range: [0, 10], source: "assumed: 0 (exact); one tooth of a 60-tooth wheel per 1 s window is 0.1 rad/s"}
  speed_lag:        {value: 0.0, unit: s, range: [0, 0.1],     source: "assumed: the believed sensor lag (hm440_sim.sensors' first-order lag), 0: none; > 0 makes the six lagged readings states. With the plant's 2 ms lag and 0.1 rad/s resolution: worst 10.8 % believing 0, 6.9 % believing 2 ms"}
  seed:             {value: 0,   unit: "1", range: [0, 4294967295],   source: "the noise's random stream"}

observer:
  # Modified Thau observer (6.69)-(6.77): the mechanism's velocities and the drive-shaft
  # torque, driven by the classical friction model f_2 (4.77) with capacities from the
  # TCU's own pressure commands, corrected by the measured speeds. The gains' and tolerance's
  # ranges: no physical bound, about two decades either side of the value.
  speed_tolerance:  {value: 1.0,   unit: rad/s, range: [0.001, 20], source: "assumed: the linear band of f_2 (4.77); the seed's 1e-3 rad/s band is far too stiff to integrate at the observer's rate (slope T_cap/tol over the turbine inertia)"}
  velocity_gain:    {value: 200.0, unit: 1/s, range: [1, 10000],   source: "assumed: output injection K on each measured velocity (eigenvalues of A - KC near -200 1/s, 6.67)"}
  shaft_torque_gain: {value: 2.0e4, unit: N*m/rad, range: [0, 2.0e+6], source: "assumed: correction of the drive-shaft torque estimate from the wheel-speed error"}
  substeps:         {value: 10,    unit: "1", range: [1, 1000],   source: "assumed: explicit Euler substeps per update; keeps (T_cap/tol) dt / I_t below 1"}

torque_estimator:
  # The 'kalman' estimator (hm440_observer/kalman.py, docs/estimator.md): an augmented-state
  # Kalman filter on the rigid-body model with the drive-shaft torque and one state per friction
  # row (its torque while it holds, a capacity scale while it slips), from all six member speeds
  # and the commanded pressures through the actuator model. Its belief, apart from the plant's.
  # "measured" below: RMS error in % of the element's peak, worst oncoming/off-going element over
  # the six PID shifts with the plant's mu x1, x0.6, x1.4, sensor noise 0.05 rad/s.
  # Ranges: a tuning has no physical bound; each spans two decades or more either side of
  # the value, around every value measured below.
  speed_noise_sd:      {value: 0.05,   unit: rad/s, range: [1.0e-4, 10], source: "assumed: the believed speed-sensor noise, R = sd^2 per reading: the sensor suggested for estimator studies (sensors.speed_noise_sd); kept with exact sensors (worst then 1.7 %)"}
  speed_lag:           {value: 0.0,    unit: s, range: [0, 0.1],     source: "assumed: the believed sensor lag (hm440_sim.sensors' first-order lag), 0: none; > 0 makes the six lagged readings states. With the plant's 2 ms lag: worst 22.4 % believing 0, 7.5 % believing 2 ms (with 0.1 rad/s resolution)"}
  force_noise:         {value: 0.05,   unit: N*m/s^(1/2), range: [1.0e-4, 100], source: "assumed: model error in each generalized force (through M^-1 into the velocities): the converter map at noisy speeds (~0.1 N*m a reading, 0.003 N*m/s^0.5) and the 1 ms discretisation. The first lever: measured 1 -> 12.1 %, 0.1 -> 2.0 %, 0.05 -> 1.9 %, 0.01 -> 2.0 %; a large value lets the heavy wheel's velocity wander, and the wheel is what holds T_D"}
  shaft_noise:         {value: 1.0,    unit: N*m/s^(1/2), range: [0.001, 10000], source: "assumed: error of the compliant-shaft model T_D_dot = k (w_C2R1/R_FD - w_wheel), the plant's own (3.25): discretisation only; measured 0.1 and 1 -> 1.9 %, 10 -> 2.8 %, 100 -> 7.3 % (with three element torques unknown in three equations, the twist is what fixes T_D). A stiff shaft's T_D is a reaction and takes locked_torque_noise"}
  locked_torque_noise: {value: 3000.0, unit: N*m/s^(1/2), range: [1, 1.0e+6], source: "assumed: random walk of a holding element's (reaction) torque, which moves by up to ~5000 N*m/s in a torque phase; measured 100 -> 2.8 %, 3000 and 100000 -> 1.9 % (with force_noise small, the velocity model sets the bandwidth)"}
  slip_scale_noise:    {value: 0.3,    unit: 1/s^(1/2), range: [0.001, 10], source: "assumed: random walk of a slipping element's capacity scale, its unknown mu (which falls ~40 % from lock-up to 100 rad/s of slip in the nominal curve: the plant's business, not ours); measured 0.03 -> 20 %, 0.1 -> 3.5 %, 0.3 -> 1.9 %, 1 -> 2.5 %, 3 -> 4.7 %; no slipping parameterisation at all (torques as random walks) -> 28 %"}
  initial_torque_sd:   {value: 300.0,  unit: N*m, range: [1, 10000], source: "assumed: a holding element's torque before the speeds have said anything, the size of the largest static reaction (B12 ~450 N*m at stall in 1st, friction.elements)"}
  initial_shaft_sd:    {value: 300.0,  unit: N*m, range: [1, 10000], source: "assumed: T_D at the start, taken as the cruising road load: off by a launch's acceleration at most"}
  initial_scale_sd:    {value: 0.5,    unit: "1", range: [0.001, 10], source: "assumed: a slipping element's mu scale before the speeds have said anything: half the nominal, inside the believed range"}
  pinned_sd:           {value: 1.0e-3, unit: N*m, range: [1.0e-9, 1], source: "assumed: a pinned row's state is out of the dynamics; this only keeps the covariance positive definite"}
  mu_low:              {value: 0.2,    unit: "1", range: [0.001, 1], source: "assumed: lowest believed mu as a fraction of the nominal mu at rest (A + B = 0.1135): 0.023, below the nominal curve at large slip (A = 0.0631) x0.6 = 0.038 (scale 0.33) with margin; 0.5 clamps the scale of a x0.6 plant's slipping element (measured 42 %), 0.1 measures as 0.2"}
  mu_high:             {value: 2.5,    unit: "1", range: [1, 10], source: "assumed: highest believed mu as a fraction of the nominal at rest: 0.28, above x1.4 at rest (0.159) with margin; bounds every estimate (an element's box at this mu) and the scales; 1.6 and 4.0 measure as 2.5"}
  pin_torque:          {value: 1.0,    unit: N*m, range: [0.001, 100], source: "assumed: a row whose capacity at the highest believed mu is below this carries nothing (pinned): ~2 % of the smallest shift torque (C4, ~40 N*m), a clutch's capacity at 0.8 kPa; 5 N*m pins releasing elements too early (4.4 %)"}
  overrun_slip:        {value: 0.3,    unit: rad/s, range: [0.001, 10], source: "assumed: a sprag row over-runs beyond this slip in its free direction: ~4 sd of a slip read from 0.05 rad/s sensors (~0.07 rad/s); 0.1 -> 3.2 % (holding sprags pinned on noise)"}
  overrun_time:        {value: 0.003,  unit: s, range: [1.0e-4, 0.1],     source: "assumed: ... for this long: with 0.1 rad/s resolution one reading past 0.3 rad/s pinned the C1 sprag as it took the 2-1 (mu x0.6: C1 4.2 % at 1 ms, 0.4 % at 3 ms); a real over-run keeps growing, so 3 ms costs nothing"}
  slip_on:             {value: 1.0,    unit: rad/s, range: [0.01, 20], source: "assumed: a row slips (torque = capacity x scale) beyond this slip, the sequencer's lock_slip (~14 sd); below slip_off it holds (torque a random walk, which can follow a slipping torque too, only without the pressure's help); 0.5/0.25 -> 2.2 %, 3/1.5 -> 1.9 %"}
  slip_off:            {value: 0.5,    unit: rad/s, range: [0.01, 20], source: "assumed: hysteresis below slip_on, see slip_on"}
  rolling_band:        {value: 0.1,    unit: rad/s, range: [0.001, 10], source: "assumed: the rolling resistance (a Coulomb force, 3.27) taken linear in the wheel speed within this band: its sign near standstill (0.03 m/s)"}
  actuator_step:       {value: 1.0e-3, unit: s, range: [1.0e-5, 0.01],     source: "assumed: RK4 step of the actuator model (hydraulics.actuator_rate), the plant's own (solver.time_step)"}
  max_step:            {value: 0.1,    unit: s, range: [0.001, 10],     source: "assumed: updates further apart than this (lost messages) restart the filter rather than predict across the gap: 100 control periods"}

solver:
  time_step:   {value: 1.0e-3, unit: s, range: [1.0e-6, 0.01], source: "assumed: RK4 step, one per 1 kHz control step; the fastest modes (hydraulic laminar region ~9 ms, shaft with a slipping clutch ~40 Hz) are resolved, and against 0.25 ms the seed-5.3 output torque differs by 0.5 % of its peak (docs/model.md)"}
  output_step: {value: 1.0e-3, unit: s, range: [1.0e-5, 1], source: "assumed: trace sample period (1 kHz, the ROS control rate)"}

# --------------------------------------------------------------------------- TCU
# Transmission control unit (hm440_tcu): schedule, sequencer, Table 6.1 PIDs,
# calibrated open-loop profiles. Pressures are desired pressures for the fast
# actuator (6.2), Pa; the actuator clamps them to [0, line pressure].
tcu:
  holding_pressure:
    c1:  {value: 1.0e6, unit: Pa, range: [0, 3.0e+6], source: "assumed: line pressure (hydraulics.line_pressure); chapter 6 locks C2 at ~1000 kPa (Fig. 6.4)"}
    c2:  {value: 1.0e6, unit: Pa, range: [0, 3.0e+6], source: "assumed: line pressure, as Fig. 6.4 after lock-up"}
    c3:  {value: 1.0e6, unit: Pa, range: [0, 3.0e+6], source: "assumed: line pressure (Fig. 6.10 reaches ~800 kPa at lock-up and keeps rising)"}
    c4:  {value: 1.0e6, unit: Pa, range: [0, 3.0e+6], source: "assumed: line pressure; C4 needs ~150 kPa in 4th at WOT (friction.elements.c4), a 6x margin"}
    b12: {value: 1.0e6, unit: Pa, range: [0, 3.0e+6], source: "assumed: line pressure, as the seed-5.x scenarios keep B12 applied"}
    br:  {value: 1.0e6, unit: Pa, range: [0, 3.0e+6], source: "assumed: line pressure"}
  gear_elements:
    "1": {value: [c1, b12], unit: "-", source: "Table 4.1"}
    "2": {value: [c1, c2, b12], unit: "-", source: "Table 4.1 (C2, B12) plus C1, which free-wheels in 2nd and is kept applied so that 2-1 is a single release (6.1.6: C1 engages by itself), as seed-5.3 keeps it until the 2-3"}
    "3": {value: [c2, c3], unit: "-", source: "Table 4.1; C1 is off from the 2-3 on, since in 4th its sprag would drag (slip w_t - w_S1 > 0)"}
    "4": {value: [c2, c3, c4], unit: "-", source: "Table 4.1 (C2, C4) plus C3, whose sprag over-runs in 4th (6.1.3) and catches 3rd by itself in a 4-3 (6.1.4)"}
    R:   {value: [c1, br], unit: "-", source: "Table 4.1 / (4.70)"}
  power_on_throttle: {value: 15.0, unit: deg, range: [0, 90], source: "assumed: a shift is power-on at this throttle or more with the engine faster than the turbine (the converter drives)"}
  downshift_speed_limit: {value: 0.9, unit: "1", range: [0.1, 1], source: "assumed: a downshift is refused while the target gear would turn the turbine (the engine, within the converter's slip) faster than this fraction of engine.rev_limit_start"}
  release_ramp: {value: 0.3, unit: s, range: [0, 5], source: "assumed: power-off, a released element ramps to zero over this time (nothing to hold back: the engine is driven)"}
  output_speed_filter: {value: 0.05, unit: s, range: [0, 1], source: "assumed: first-order low-pass of the output (and, for the speed ratio, the turbine) speed used by the schedule, the shift progress and the PID plans; attenuates the ~12 Hz drive-shaft mode ~4x"}
  schedule:
    # sf_car-style tables: vehicle speed (m/s) at which to shift, over throttle (deg).
    throttle:  {value: [0.0, 10.0, 30.0, 50.0, 70.0, 90.0], unit: deg, range: [0, 90], source: "assumed: breakpoints in the style of MathWorks' automatic transmission example (sf_car)"}
    up_12:     {value: [5.0, 5.0, 4.1, 4.2, 4.4, 4.57], unit: m/s, range: [0, 70], source: "assumed: WOT value puts the 1-2 near 2.5 s of the chapter-5 launch (Fig. 5.3); part throttle earlier; at idle throttle 5 m/s, 1 m/s above the 2-1 line"}
    up_23:     {value: [8.0, 8.0, 8.0, 8.1, 8.3, 8.51], unit: m/s, range: [0, 70], source: "assumed: WOT value puts the 2-3 near 6 s (Fig. 5.3)"}
    up_34:     {value: [11.5, 11.5, 12.0, 12.5, 13.0, 13.5], unit: m/s, range: [0, 70], source: "assumed: WOT value puts the 3-4 near 14 s (Fig. 5.3)"}
    down_21:   {value: [4.0, 4.0, 3.0, 3.1, 3.2, 3.4], unit: m/s, range: [0, 70], source: "assumed: closed throttle at 4 m/s (turbine 107 rad/s in 1st, above the 68 rad/s idle): with idle-speed control the car creeps at ~3.9 m/s in 2nd, so a lower line would never be crossed"}
    down_32:   {value: [7.0, 7.0, 7.0, 7.0, 7.0, 7.0], unit: m/s, range: [0, 70], source: "assumed: 7 m/s at every throttle (25 km/h; turbine 100 rad/s in 2nd), which keeps the closed-throttle 3rd, a free-wheel on C3's sprag, short"}
    down_43:   {value: [9.5, 9.5, 10.0, 10.5, 11.0, 11.5], unit: m/s, range: [0, 70], source: "assumed: closed throttle at 9.5 m/s (turbine 61 rad/s in 4th, below the ~68 rad/s idle: engine braking has ended)"}
    min_hysteresis: {value: 1.0, unit: m/s, range: [0, 10], source: "assumed: every downshift line lies at least this far below the upshift line of the same pair"}
    debounce:  {value: 0.2, unit: s, range: [0, 5], source: "assumed: a schedule request must hold this long before it becomes a shift"}
  sequencer:
    inertia_start_progress: {value: 0.03, unit: "1", range: [0, 1], source: "assumed: the inertia phase starts when the ratio w_t/w_out has moved 3 % of the way to the target gear"}
    lock_slip:       {value: 1.0, unit: rad/s, range: [0, 20], source: "assumed: the oncoming element counts as synchronised when its measured slip stays within this"}
    lock_hold:       {value: 0.005, unit: s, range: [0, 1], source: "assumed: ... for this long (5 control periods); then it ramps to holding pressure, which makes it hold"}
    min_output_speed: {value: 2.0, unit: rad/s, range: [0, 50], source: "assumed: below it the speed ratio is not evaluated"}
    torque_timeout:  {value: 1.5, unit: s, range: [0, 10], source: "assumed: longest torque phase before the sequencer moves on"}
    inertia_timeout: {value: 2.5, unit: s, range: [0, 10], source: "assumed: longest inertia phase before lock-up is forced"}
    release_hold:    {value: 0.1, unit: s, range: [0, 5], source: "assumed: a free-wheel (power-off sprag) downshift completes when the released element has been commanded to 0 this long"}
    sync_progress:   {value: 0.5, unit: "1", range: [0, 1], source: "assumed: the shift counts as past its half (an oncoming element at zero slip is synchronising, not slipping at the start) from this measured progress on; the lock test, the PID's and the SMC's sync latch"}
  shift_control:
    # What every closed-loop shift law (pid, smc) shares: the active damping of the drive
    # shaft through the slipping element (hm440_tcu/controllers/damping.py) and the sync latch.
    shaft_damping: {value: 15.0, unit: N*m*s/rad, range: [0, 1500], source: "assumed: active damping of the drive-shaft mode while an element slips: the slipping element's torque is modulated to put -D (w_out - R_FD w_wheel) on the output, led by the actuator's tau. The seed's mu(dw) (6.11) falls with slip, so a slipping element damps that mode negatively (~ -6 N*m*s/rad at the end of a 1-2 at WOT): the oscillation that grows before every lock-up in seed-5.3"}
    shaft_damping_filter: {value: 0.003, unit: s, range: [0, 0.1], source: "assumed: low-pass on the twist-rate derivative used for the lead"}
    sync_slip: {value: 2.0, unit: rad/s, range: [0, 50], source: "assumed: once the oncoming element's slip has come this close to zero (past half the shift), its pressure may only rise until lock-up: it must not let go at sync; within it an element may also carry torque against its slip's sign (it is about to lock)"}
  pid:
    # Table 6.1, gains in SI (1 kPa = 1000 Pa). Every controller of a shift also gets
    # gain_scale: with the seed's gains as printed, the derivative loop gain
    # K_D * (dT/dP) / I_eff (I_eff the inertia the element's slip sees at once, from
    # J M^-1 J^T) is 375-761 (3.75e5 for 2-1); a 1 kHz loop through the 20 ms
    # actuator (6.2) is stable only below 2 tau / T - 1 = 39 and rings (limit cycle
    # 0 <-> line pressure at ~25 Hz) above. The scale keeps Table 6.1's gain ratios and
    # puts K_D dT/dP / I_eff near 2 (3-2's gains are already there: scale 1).
    # proportional_authority and integral_authority multiply K_P and K_I further, so their
    # authority is not tied to the derivative loop's stability; plan_slow_error and
    # plan_hold_error let the plan wait for a lagging applied element (docs/model.md, "Robust
    # over the friction spread"). The values are hm440 tune's (docs/tuning.md), each source says which.
    # Ranges: no physical bound on a gain: K_P, K_I, K_D from 0 (the term off) to 100x
    # Table 6.1's; gain_scale 1e-7 to 10 (1: the table as printed). Times 0 to 5 s (a shift
    # takes under 1.5 s); desired_factor a ratio of member speeds (+-4 in this gear set).
    derivative_filter: {value: 0.005, unit: s, range: [0, 0.5], source: "assumed: first-order filter on de/dt; the seed gives none"}
    takeover_bleed: {value: 0.05, unit: s, range: [0, 1], source: "assumed: a released element whose law takes over mid-shift (the sliding-mode law's fallback) starts from the pressure it had and reaches its own feed-forward with this time constant, so the hand-over is bumpless (2.5 actuator time constants); 0: at once"}
    "1-2":
      gain_scale:  {value: 0.00776, unit: "1", range: [1.0e-7, 10], source: "tuned: hm440 tune pid-1-2 (seed 7, best of 200 trials on 64 seed-6.2 samples + the nominal; docs/tuning.md); K_D dT/dP / I_eff = 2.9 (I_eff 0.0121 kg m^2 for the C2 slip with B12 held, dT/dP = 4.5e-4 N m/Pa at mu(0)); hand-set 0.005"}
      proportional_authority: {value: 46.6, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-1-2 (docs/tuning.md): K_P = 100 kPa/(rad/s) x gain_scale x 46.6 = 36 kPa/(rad/s); hand-set 1 (Table 6.1's ratio to K_D)"}
      integral_authority: {value: 130.0, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-1-2 (docs/tuning.md): K_I = 400 kPa/rad x gain_scale x 130 = 404 kPa/(rad s), so a 5 rad/s lag adds 2 MPa/s; hand-set 1 (20 kPa/s per 10 rad/s: too slow for a 40 % low mu, docs/robustness.md)"}
      plan_slow_error: {value: 4.25, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-1-2 (docs/tuning.md): the plan slows once C2 lags it by more (too little capacity: low mu)"}
      plan_hold_error: {value: 7.66, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-1-2 (docs/tuning.md): ... and waits for C2 at this lag, so a late C2 follows the plan's smooth end instead of catching up"}
      delay:       {value: 0.15, unit: s, range: [0, 5], source: "assumed: progress plan starts once C2 has taken the torque (fill_time)"}
      duration:    {value: 0.478, unit: s, range: [0, 5], source: "tuned: hm440 tune pid-1-2 (docs/tuning.md): plan length; hand-set 0.5 (with the delay and lock-up ~0.6 s, Monte Carlo 1-2 shifts take 0.68 s, section 6.2)"}
      fill_time:   {value: 0.15, unit: s, range: [0, 5], source: "assumed: torque phase; C2's feedforward ramps to the turbine torque over this time (about two periods of the ~12 Hz shaft mode, so the torque-phase drop excites it little)"}
      fill_delay:  {value: 0.0, unit: s, range: [0, 5], source: "the oncoming feedforward starts at the command"}
      handover_progress: {value: 0.0, unit: "1", range: [0, 1], source: "upshift: feedforward by time, not by progress"}
      hold_margin: {value: 0.0, unit: "1", range: [0, 1], source: "no released element"}
      lockup_ramp: {value: 0.2, unit: s, range: [0, 5], source: "assumed: C2 to holding pressure after lock-up (Fig. 6.4 rises to ~1000 kPa)"}
      c2:
        role:      {value: apply, unit: "-", source: "6.1.1: C2 engages, C1 over-runs"}
        reference: {value: carrier1_ring2, unit: "-", source: "Table 6.1 reference speed w_C1R2"}
        desired:   {value: turbine, unit: "-", source: "Table 6.1 desired speed w_t; e_12 = w_t - w_C1R2 (6.3) is positive in 1st: used with its sign, about the plan"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 1.0e5, unit: Pa/(rad/s), range: [0, 1.0e+7], source: "Table 6.1 K_P 100 kPa/(rad/s)"}
        ki: {value: 4.0e5, unit: Pa/rad, range: [0, 4.0e+7], source: "Table 6.1 K_I 400 kPa/rad"}
        kd: {value: 1.0e4, unit: Pa/(rad/s^2), range: [0, 1.0e+6], source: "Table 6.1 K_D 10 kPa/(rad/s^2)"}
    "2-3":
      gain_scale:  {value: 0.00753, unit: "1", range: [1.0e-7, 10], source: "tuned: hm440 tune pid-2-3 (seed 7, trial 97; docs/tuning.md); hand-set 0.003 (assumed: K_D dT/dP / I_eff = 1.8 for C3 (I_eff 0.0077 kg m^2), 2.0 for B12)"}
      proportional_authority: {value: 6.74, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-2-3 (seed 7, trial 97; docs/tuning.md); hand-set 1.0 (K_P = Table 6.1 K_P x gain_scale x this (1: the table's ratio to K_D))"}
      integral_authority: {value: 231.0, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-2-3 (seed 7, trial 97; docs/tuning.md); hand-set 1.0 (K_I = Table 6.1 K_I x gain_scale x this (1: the table's ratio to K_D))"}
      plan_slow_error: {value: 4.79, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-2-3 (seed 7, trial 97; docs/tuning.md); hand-set 0.0 (the plan runs by time alone (plan_hold_error 0))"}
      plan_hold_error: {value: 36.3, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-2-3 (seed 7, trial 97; docs/tuning.md); hand-set 0.0 (0: the plan never waits)"}
      delay:       {value: 0.13, unit: s, range: [0, 5], source: "assumed: = fill_delay + fill_time"}
      duration:    {value: 0.517, unit: s, range: [0, 5], source: "tuned: hm440 tune pid-2-3 (seed 7, trial 97; docs/tuning.md); hand-set 0.5 (assumed)"}
      fill_time:   {value: 0.08, unit: s, range: [0, 5], source: "assumed: torque phase, C3 takes the torque from B12"}
      fill_delay:  {value: 0.05, unit: s, range: [0, 5], source: "assumed: B12 first comes down from holding to its feedforward (2.5 actuator time constants), then C3 takes over; without it B12 still holds while C3 fills, the output torque dips below 3rd gear's and the turbine flares ~4 rad/s"}
      handover_progress: {value: 0.0, unit: "1", range: [0, 1], source: "upshift"}
      hold_margin: {value: 0.0, unit: "1", range: [0, 1], source: "assumed: B12 hands over exactly what C3 takes (Fig. 6.10: B12 at zero by the end of the torque phase)"}
      lockup_ramp: {value: 0.2, unit: s, range: [0, 5], source: "assumed"}
      c3:
        role:      {value: apply, unit: "-", source: "6.1.2: C3 engages"}
        reference: {value: sun1, unit: "-", source: "Table 6.1 reference w_S1"}
        desired:   {value: turbine, unit: "-", source: "Table 6.1 desired w_t; e_23,C3 = w_t - w_S1 (6.4) is negative in 2nd (w_S1 = 1.863 w_t): oriented so that lag means more pressure"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 1.0e5, unit: Pa/(rad/s), range: [0, 1.0e+7], source: "Table 6.1 K_P 100 kPa/(rad/s)"}
        ki: {value: 1.0e4, unit: Pa/rad, range: [0, 1.0e+6], source: "Table 6.1 K_I 10 kPa/rad"}
        kd: {value: 1.0e4, unit: Pa/(rad/s^2), range: [0, 1.0e+6], source: "Table 6.1 K_D 10 kPa/(rad/s^2)"}
      b12:
        role:      {value: release, unit: "-", source: "6.1.2: B12 disengages; reduced to zero by the end of the torque phase (Fig. 6.10)"}
        reference: {value: sun2, unit: "-", source: "Table 6.1 reference w_S2"}
        desired:   {value: turbine, unit: "-", source: "Table 6.1 desired w_t; e_23,B12 = w_t - w_S2 (6.5), release role: pressure rises only if the shift runs ahead of its plan (or flares back)"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 1.0e5, unit: Pa/(rad/s), range: [0, 1.0e+7], source: "Table 6.1 K_P 100 kPa/(rad/s)"}
        ki: {value: 1.0e4, unit: Pa/rad, range: [0, 1.0e+6], source: "Table 6.1 K_I 10 kPa/rad"}
        kd: {value: 1.0e4, unit: Pa/(rad/s^2), range: [0, 1.0e+6], source: "Table 6.1 K_D 10 kPa/(rad/s^2)"}
    "3-4":
      gain_scale:  {value: 0.0895, unit: "1", range: [1.0e-7, 10], source: "tuned: hm440 tune pid-3-4 (seed 7, trial 97; docs/tuning.md); hand-set 0.03 (assumed: K_D dT/dP / I_eff = 2.3 (I_eff 0.0060 kg m^2 for the C4 slip with C2 held))"}
      proportional_authority: {value: 72.4, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-3-4 (seed 7, trial 97; docs/tuning.md); hand-set 1.0 (K_P = Table 6.1 K_P x gain_scale x this (1: the table's ratio to K_D))"}
      integral_authority: {value: 48.0, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-3-4 (seed 7, trial 97; docs/tuning.md); hand-set 1.0 (K_I = Table 6.1 K_I x gain_scale x this (1: the table's ratio to K_D))"}
      plan_slow_error: {value: 3.0, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-3-4 (seed 7, trial 97; docs/tuning.md); hand-set 0.0 (the plan runs by time alone (plan_hold_error 0))"}
      plan_hold_error: {value: 34.0, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-3-4 (seed 7, trial 97; docs/tuning.md); hand-set 0.0 (0: the plan never waits)"}
      delay:       {value: 0.08, unit: s, range: [0, 5], source: "assumed: = fill_time"}
      duration:    {value: 0.37, unit: s, range: [0, 5], source: "tuned: hm440 tune pid-3-4 (seed 7, trial 97; docs/tuning.md); hand-set 0.5 (assumed)"}
      fill_time:   {value: 0.08, unit: s, range: [0, 5], source: "assumed: torque phase"}
      fill_delay:  {value: 0.0, unit: s, range: [0, 5], source: "the oncoming feedforward starts at the command"}
      handover_progress: {value: 0.0, unit: "1", range: [0, 1], source: "upshift"}
      hold_margin: {value: 0.0, unit: "1", range: [0, 1], source: "no released element"}
      lockup_ramp: {value: 0.2, unit: s, range: [0, 5], source: "assumed"}
      c4:
        role:      {value: apply, unit: "-", source: "6.1.3: C4 engages, C3 over-runs"}
        reference: {value: sun1, unit: "-", source: "Table 6.1 reference w_S1"}
        desired:   {value: case, unit: "-", source: "Table 6.1 desired 0; e_34 = -w_S1 (6.6) is negative in 3rd: oriented so that lag means more pressure"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 10.0, unit: Pa/(rad/s), range: [0, 1000], source: "Table 6.1 K_P 0.01 kPa/(rad/s)"}
        ki: {value: 1.0e3, unit: Pa/rad, range: [0, 1.0e+5], source: "Table 6.1 K_I 1 kPa/rad"}
        kd: {value: 1.0e3, unit: Pa/(rad/s^2), range: [0, 1.0e+5], source: "Table 6.1 K_D 1 kPa/(rad/s^2)"}
    "4-3":
      gain_scale:  {value: 0.00658, unit: "1", range: [1.0e-7, 10], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 0.003 (assumed: K_D dT/dP / I_eff = 2.3)"}
      proportional_authority: {value: 4.67, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 1.0 (K_P = Table 6.1 K_P x gain_scale x this (1: the table's ratio to K_D))"}
      integral_authority: {value: 244.0, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 1.0 (K_I = Table 6.1 K_I x gain_scale x this (1: the table's ratio to K_D))"}
      plan_slow_error: {value: 3.28, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 0.0 (the plan runs by time alone (plan_hold_error 0))"}
      plan_hold_error: {value: 23.9, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 0.0 (0: the plan never waits)"}
      delay:       {value: 0.05, unit: s, range: [0, 5], source: "assumed: C4 settles at its release feedforward first"}
      duration:    {value: 0.445, unit: s, range: [0, 5], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 0.4 (assumed)"}
      fill_time:   {value: 0.0, unit: s, range: [0, 5], source: "no controlled oncoming element (C3's sprag)"}
      fill_delay:  {value: 0.0, unit: s, range: [0, 5], source: "the oncoming feedforward starts at the command"}
      handover_progress: {value: 0.0, unit: "1", range: [0, 1], source: "-"}
      hold_margin: {value: 0.251, unit: "1", range: [0, 1], source: "tuned: hm440 tune pid-4-3 (seed 7, trial 73; docs/tuning.md); hand-set 0.1 (assumed: C4's feedforward goes from 110 % of what holds 4th (less the planned turbine acceleration) at the command to 90 % at the plan's end, so the sprag's sync is always reached (Fig. 6.23: ~300 kPa, then ~40 kPa))"}
      lockup_ramp: {value: 0.1, unit: s, range: [0, 5], source: "assumed: once C3's sprag holds, C4 ramps to zero over this time (the downshift's torque phase, after the inertia phase)"}
      c4:
        role:      {value: release, unit: "-", source: "6.1.4: C4 disengages, C3's sprag engages by itself"}
        reference: {value: sun1, unit: "-", source: "Table 6.1 reference w_S1"}
        desired:   {value: turbine, unit: "-", source: "Table 6.1 desired w_t; e_43 = w_t - w_S1 (6.7) > 0 in 4th would hold C4 at line pressure: release role about the plan"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 1.0e5, unit: Pa/(rad/s), range: [0, 1.0e+7], source: "Table 6.1 K_P 100 kPa/(rad/s)"}
        ki: {value: 1.0e4, unit: Pa/rad, range: [0, 1.0e+6], source: "Table 6.1 K_I 10 kPa/rad"}
        kd: {value: 1.0e4, unit: Pa/(rad/s^2), range: [0, 1.0e+6], source: "Table 6.1 K_D 10 kPa/(rad/s^2)"}
    "3-2":
      gain_scale:  {value: 1.55, unit: "1", range: [1.0e-7, 10], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 1.0 (Table 6.1 as printed: K_D dT/dP / I_eff = 6.8 (B12), 5.9 (C3))"}
      proportional_authority: {value: 9.19, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 1.0 (K_P = Table 6.1 K_P x gain_scale x this (1: the table's ratio to K_D))"}
      integral_authority: {value: 6.83, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 1.0 (K_I = Table 6.1 K_I x gain_scale x this (1: the table's ratio to K_D))"}
      plan_slow_error: {value: 3.97, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 0.0 (the plan runs by time alone (plan_hold_error 0))"}
      plan_hold_error: {value: 21.4, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 0.0 (0: the plan never waits)"}
      delay:       {value: 0.05, unit: s, range: [0, 5], source: "assumed"}
      duration:    {value: 0.518, unit: s, range: [0, 5], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 0.4 (assumed)"}
      fill_time:   {value: 0.0, unit: s, range: [0, 5], source: "-"}
      fill_delay:  {value: 0.0, unit: s, range: [0, 5], source: "the oncoming feedforward starts at the command"}
      handover_progress: {value: 0.8, unit: "1", range: [0, 1], source: "assumed: B12's feedforward builds from 80 % progress, so it holds at the 2nd-gear sync point"}
      hold_margin: {value: 0.193, unit: "1", range: [0, 1], source: "tuned: hm440 tune pid-3-2 (seed 7, trial 83; docs/tuning.md); hand-set 0.1 (assumed: C3's feedforward from 110 % to 90 % of what holds 3rd (less the planned acceleration and what B12 takes))"}
      lockup_ramp: {value: 0.15, unit: s, range: [0, 5], source: "assumed: B12 to holding and C3 to zero over this time once sun-2 has stopped"}
      b12:
        role:      {value: apply, unit: "-", source: "6.1.5: B12 engages"}
        reference: {value: sun2, unit: "-", source: "Table 6.1 reference w_S2"}
        desired:   {value: case, unit: "-", source: "Table 6.1 desired 0; e_32,B12 = -w_S2 (6.8) is negative in 3rd: oriented so that lag means more pressure"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 300.0, unit: Pa/(rad/s), range: [0, 30000], source: "Table 6.1 K_P 0.3 kPa/(rad/s)"}
        ki: {value: 400.0, unit: Pa/rad, range: [0, 40000], source: "Table 6.1 K_I 0.4 kPa/rad"}
        kd: {value: 100.0, unit: Pa/(rad/s^2), range: [0, 10000], source: "Table 6.1 K_D 0.1 kPa/(rad/s^2)"}
      c3:
        role:      {value: release, unit: "-", source: "6.1.5: C3 disengages, reduced to zero by the end of the inertia phase (Fig. 6.29)"}
        reference: {value: sun1, unit: "-", source: "Table 6.1 reference w_S1"}
        desired:   {value: turbine, unit: "-", source: "Table 6.1 desired 1.863 w_t; e_32,C3 = 1.863 w_t - w_S1 (6.9), release role about the plan"}
        desired_factor: {value: 1.863, unit: "1", range: [-10, 10], source: "Table 6.1: sun-1/turbine in 2nd (1.8634 from the tooth counts)"}
        kp: {value: 100.0, unit: Pa/(rad/s), range: [0, 10000], source: "Table 6.1 K_P 0.1 kPa/(rad/s)"}
        ki: {value: 1.0e3, unit: Pa/rad, range: [0, 1.0e+5], source: "Table 6.1 K_I 1 kPa/rad"}
        kd: {value: 100.0, unit: Pa/(rad/s^2), range: [0, 10000], source: "Table 6.1 K_D 0.1 kPa/(rad/s^2)"}
    "2-1":
      gain_scale:  {value: 1.12e-05, unit: "1", range: [1.0e-7, 10], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 1.5e-5 (assumed: K_P dT/dP / I_eff = K_D dT/dP / I_eff = 5.6 /s (Table 6.1's K_P = K_D here: the K_D-based scale of the other shifts would leave K_P at 2 /s, too weak to pull the turbine to the sprag's sync))"}
      proportional_authority: {value: 31.1, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 1.0 (K_P = Table 6.1 K_P x gain_scale x this (1: the table's ratio to K_D))"}
      integral_authority: {value: 0.611, unit: "1", range: [0, 1000], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 1.0 (K_I = Table 6.1 K_I x gain_scale x this (1: the table's ratio to K_D))"}
      plan_slow_error: {value: 4.74, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 0.0 (the plan runs by time alone (plan_hold_error 0))"}
      plan_hold_error: {value: 37.4, unit: rad/s, range: [0, 500], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 0.0 (0: the plan never waits)"}
      delay:       {value: 0.05, unit: s, range: [0, 5], source: "assumed"}
      duration:    {value: 0.553, unit: s, range: [0, 5], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 0.4 (assumed)"}
      fill_time:   {value: 0.0, unit: s, range: [0, 5], source: "no controlled oncoming element (C1's sprag)"}
      fill_delay:  {value: 0.0, unit: s, range: [0, 5], source: "the oncoming feedforward starts at the command"}
      handover_progress: {value: 0.0, unit: "1", range: [0, 1], source: "-"}
      hold_margin: {value: 0.235, unit: "1", range: [0, 1], source: "tuned: hm440 tune pid-2-1 (seed 7, trial 89; docs/tuning.md); hand-set 0.1 (assumed: C2's feedforward from 110 % to 90 % of what holds 2nd (Fig. 6.35: from ~1000 to ~200 kPa))"}
      lockup_ramp: {value: 0.1, unit: s, range: [0, 5], source: "assumed: once C1's sprag holds, C2 ramps to zero over this time (the downshift's torque phase)"}
      c2:
        role:      {value: release, unit: "-", source: "6.1.6: C2 disengages, C1's sprag engages by itself"}
        reference: {value: sun1, unit: "-", source: "Table 6.1 reference w_S1"}
        desired:   {value: turbine, unit: "-", source: "Table 6.1 desired w_t; e_21 = w_t - w_S1 (6.10), release role about the plan"}
        desired_factor: {value: 1.0, unit: "1", range: [-10, 10], source: "Table 6.1"}
        kp: {value: 1.0e7, unit: Pa/(rad/s), range: [0, 1.0e+9], source: "Table 6.1 K_P 10,000 kPa/(rad/s)"}
        ki: {value: 4.0e7, unit: Pa/rad, range: [0, 4.0e+9], source: "Table 6.1 K_I 40,000 kPa/rad"}
        kd: {value: 1.0e7, unit: Pa/(rad/s^2), range: [0, 1.0e+9], source: "Table 6.1 K_D 10,000 kPa/(rad/s^2)"}
  smc:
    # Sliding-mode shift laws (seed 6.3, (6.12)-(6.58), extended to all six shifts;
    # hm440_tcu/controllers/smc.py, docs/smc.md). Each controlled element's surface
    # r = (s - s_ref) + lambda int (s - s_ref) dt on its slip about the shift's plan,
    # driven by dr/dt = -kappa r - eta sat(r / phi). Ranges: nothing physical bounds lambda
    # or kappa (two decades either side of the value), eta (0: off, to 1e4 rad/s^2), phi
    # (1e-3 to 100 rad/s) or release_decay (0: linear, to 1000 1/s).
    switching_gain: {value: 0.0, unit: rad/s^2, range: [0, 10000], source: "assumed: eta of the switching term; 0 = the seed's continuous v = -kappa r (6.23)"}
    boundary_layer: {value: 1.0, unit: rad/s, range: [0.001, 100], source: "assumed: phi, the switching term's boundary layer (linear within +-phi of the surface)"}
    acceleration_filter: {value: 0.01, unit: s, range: [0, 0.5], source: "assumed: low-pass on the derivative of the (already low-passed) output speed, dw_out/dt in the law"}
    "1-2":
      surface_slope:  {value: 5.0, unit: 1/s, range: [0.01, 500], source: "assumed: lambda (6.12)"}
      reaching_rate:  {value: 20.0, unit: 1/s, range: [0.2, 2000], source: "assumed: kappa (6.23)"}
      delay:          {value: 0.05, unit: s, range: [0, 5], source: "assumed: the plan starts inside the torque phase, so the inertia torque builds while C2 takes over (the ratio leaves 1st without the stall a late plan leaves after the sprag lets go)"}
      duration:       {value: 0.5, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      power_off_duration: {value: 0.5, unit: s, range: [0, 5], source: "assumed: as power-on (a lift-foot upshift: the turbine falls by itself)"}
      plan_edge:      {value: 0.15, unit: "1", range: [0.001, 0.5], source: "assumed"}
      fill_time:      {value: 0.25, unit: s, range: [0, 5], source: "assumed: C2 takes up the turbine torque over this time (longer than the PID's 0.15 s: the plan's inertia torque already adds to it)"}
      fill_delay:     {value: 0.0, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      lockup_ramp:    {value: 0.2, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
    "2-3":
      surface_slope:  {value: 5.0, unit: 1/s, range: [0.01, 500], source: "assumed: lambda (6.12)"}
      reaching_rate:  {value: 20.0, unit: 1/s, range: [0.2, 2000], source: "assumed: kappa (6.23)"}
      delay:          {value: 0.13, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      duration:       {value: 0.5, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      power_off_duration: {value: 0.5, unit: s, range: [0, 5], source: "assumed: as power-on (a lift-foot upshift: the turbine falls by itself)"}
      plan_edge:      {value: 0.15, unit: "1", range: [0.001, 0.5], source: "assumed"}
      fill_time:      {value: 0.08, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      fill_delay:     {value: 0.05, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      lockup_ramp:    {value: 0.2, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
    "3-4":
      surface_slope:  {value: 5.0, unit: 1/s, range: [0.01, 500], source: "assumed: lambda (6.12)"}
      reaching_rate:  {value: 20.0, unit: 1/s, range: [0.2, 2000], source: "assumed: kappa (6.23)"}
      delay:          {value: 0.08, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      duration:       {value: 0.5, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      power_off_duration: {value: 0.5, unit: s, range: [0, 5], source: "assumed: as power-on (a lift-foot upshift: the turbine falls by itself)"}
      plan_edge:      {value: 0.15, unit: "1", range: [0.001, 0.5], source: "assumed"}
      fill_time:      {value: 0.08, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      fill_delay:     {value: 0.0, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      lockup_ramp:    {value: 0.2, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
    "4-3":
      surface_slope:  {value: 5.0, unit: 1/s, range: [0.01, 500], source: "assumed: lambda (6.12)"}
      reaching_rate:  {value: 20.0, unit: 1/s, range: [0.2, 2000], source: "assumed: kappa (6.23)"}
      delay:          {value: 0.05, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      duration:       {value: 0.4, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      plan_edge:      {value: 0.15, unit: "1", range: [0.001, 0.5], source: "assumed"}
      lockup_ramp:    {value: 0.1, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
    "3-2":
      surface_slope:  {value: 5.0, unit: 1/s, range: [0.01, 500], source: "assumed: lambda (6.12)"}
      reaching_rate:  {value: 20.0, unit: 1/s, range: [0.2, 2000], source: "assumed: kappa (6.23)"}
      delay:          {value: 0.05, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      duration:       {value: 0.4, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      power_off_duration: {value: 1.0, unit: s, range: [0, 5], source: "assumed: closed throttle, B12 must pull the driven turbine and engine up to 2nd's speed from the vehicle's inertia: over 0.4 s that is a 70 m/s^3 jerk; the PID needs ~1 s here (its gains cannot follow 0.4 s)"}
      plan_edge:      {value: 0.15, unit: "1", range: [0.001, 0.5], source: "assumed"}
      handover_progress: {value: 0.8, unit: "1", range: [0, 1], source: "assumed: as tcu.pid"}
      lockup_ramp:    {value: 0.25, unit: s, range: [0, 5], source: "chosen with release_decay: over this time C3 (off-going) lets go and B12 goes to holding; ~2.7 periods of the 10.7 Hz drive-shaft mode, so C3's release ends as its ringing cancels what lock-up left (docs/smc.md, 3-2; the PID's linear 0.15 s left SMC's lock-up ringing on, 0.81 %)"}
      release_decay:  {value: 7.5, unit: 1/s, range: [0, 1000], source: "chosen: C3's release rate decays as exp(-7.5 t) over lockup_ramp (0 = linear). With the shaft mode fitted on shift-32's step release of C3 (67.5 rad/s, decay 10.4 1/s) the ringings of lock-up and of the release add as phasors; (7.1 1/s, 0.250 s) cancels them, measured: 0.33 % here, 0.31-0.45 % over +-5 ms and +-1 1/s around it"}
    "2-1":
      surface_slope:  {value: 5.0, unit: 1/s, range: [0.01, 500], source: "assumed: lambda (6.12)"}
      reaching_rate:  {value: 20.0, unit: 1/s, range: [0.2, 2000], source: "assumed: kappa (6.23)"}
      delay:          {value: 0.05, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      duration:       {value: 0.4, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
      plan_edge:      {value: 0.15, unit: "1", range: [0.001, 0.5], source: "assumed"}
      lockup_ramp:    {value: 0.1, unit: s, range: [0, 5], source: "assumed: as tcu.pid"}
  open_loop:
    # [t after the command (s), desired pressure (Pa)], linear in between, held after the last
    # point. Calibrated on the shift-xy scenarios (fast actuator, WOT upshifts, 50 deg power-on
    # downshifts): the PID runs' command traces, smoothed over 20 ms and reduced to a few
    # breakpoints by hand, so open loop and PID differ only in the feedback (no correction for
    # another throttle, speed or friction, no shaft damping). Each ends at the target gear's
    # holding pressure (oncoming) or 0 (off-going); the TCU completes the shift at the profile's
    # end once the oncoming element has synchronised.
    "1-2":
      c2:  {value: [[0.0, 0.0], [0.15, 4.0e5], [0.28, 5.0e5], [0.45, 5.0e5], [0.55, 4.0e5], [0.75, 1.0e6]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-12 (see above); Fig. 6.4's shape: ~400 kPa in the torque phase, a dip, then ~1000 kPa"}
    "2-3":
      c3:  {value: [[0.0, 0.0], [0.08, 2.3e5], [0.40, 2.4e5], [0.49, 1.6e5], [0.69, 1.0e6]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-23"}
      b12: {value: [[0.0, 1.5e5], [0.08, 0.0]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-23: B12 at zero by the end of the torque phase (Fig. 6.10)"}
    "3-4":
      c4:  {value: [[0.0, 0.0], [0.13, 1.6e5], [0.36, 1.65e5], [0.47, 1.1e5], [0.67, 1.0e6]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-34 (Fig. 6.17: ~140 kPa, a dip, then up)"}
    "4-3":
      c4:  {value: [[0.0, 1.0e5], [0.35, 1.05e5], [0.50, 0.0]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-43 (Fig. 6.23: C4 let down, then to 0)"}
    "3-2":
      c3:  {value: [[0.0, 1.4e5], [0.40, 1.3e5], [0.55, 0.0]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-32 (Fig. 6.29: C3 to zero by the end of the inertia phase)"}
      b12: {value: [[0.0, 0.0], [0.40, 3.0e4], [0.55, 1.0e6]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-32"}
    "2-1":
      c2:  {value: [[0.0, 3.3e5], [0.18, 2.9e5], [0.50, 3.2e5], [0.60, 0.0]], unit: "[s, Pa]", range: [[0, 5], [0, 3.0e+6]], source: "calibrated on shift-21 (Fig. 6.35: C2 from ~1000 to a few hundred kPa, then 0)"}

# --------------------------------------------------------------------------- metrics
# Shift detection and scoring (hm440_metrics), on measured signals: the commanded gear,
# the member speeds (slips and the ratio w_t / w_C2R1) and the vehicle acceleration.
# The gear ratios and which members each element connects come from the sections above.
metrics:
  detection:
    pre_window:       {value: 0.1,  unit: s, range: [0.001, 2], source: "assumed: the pre-shift acceleration is the mean over this long before the command (the MAP window of (2.1))"}
    departure_hold:   {value: 0.01, unit: s, range: [0, 0.5], source: "assumed: a departure (acceleration, slip, ratio) must persist this long to count; rejects single-sample noise and the sprag's 1-2 ms chatter"}
    accel_departure:  {value: 0.02, unit: m/s^2, range: [0, 5], source: "assumed: the torque phase starts when the acceleration leaves its pre-shift mean by more than this (seed 5.1: 'the sharp drops in the output shaft torque and the vehicle acceleration indicate the beginning of torque phase'); 1-2 % of our shifts' pre-shift acceleration (0.33-1.8 m/s^2); against the plant's truth it lags the oncoming element's first torque by 10-30 ms, the shaft's response"}
    accel_noise_factor: {value: 3.0, unit: "1", range: [0, 20], source: "assumed: the departure threshold is at least this many standard deviations of the acceleration over pre_window (a noisy accelerometer or a ringing shaft must not start the torque phase)"}
    offgoing_slip:    {value: 1.0,  unit: rad/s, range: [0, 50], source: "assumed: the inertia phase starts when the off-going element's measured slip exceeds this (it has let go: seed 5.1, 'the sprag is overrun'); the TCU's sequencer.lock_slip. Against the plant's truth (friction mode) it is found 1-4 ms after the element leaves capture"}
    ratio_leave_fraction: {value: 0.02, unit: "1", range: [0, 1], source: "assumed: or when the ratio w_t/w_C2R1 has moved from the old gear's towards the new gear's by this fraction of the old (used when no slips are given, and as a second witness)"}
    oncoming_lock_slip: {value: 1.0, unit: rad/s, range: [0, 50], source: "assumed: the shift ends when the oncoming element's measured slip stays within this (sequencer.lock_slip) ..."}
    ratio_arrive_fraction: {value: 0.02, unit: "1", range: [0, 1], source: "assumed: ... and the ratio within this fraction of the new gear's ..."}
    lock_hold:        {value: 0.1,  unit: s, range: [0, 2], source: "assumed: ... for at least this long (the seed's shift duration ends at lock-up; the hold rejects a passing synchronism)"}
    min_output_speed: {value: 1.0,  unit: rad/s, range: [0, 50], source: "assumed: below this output (C2R1) speed the ratio is undefined (standing still)"}
  scoring:
    map_window:       {value: 0.1,  unit: s, range: [0.001, 2], source: "(2.1): integral from t_o - 0.1 to t_o, gain 10 = 1 / window"}
    settle:           {value: 0.5,  unit: s, range: [0, 10], source: "assumed: the analysis window runs from the command to the shift end plus this (overshoot, oscillations, VDV)"}
    settle_window:    {value: 0.2,  unit: s, range: [0.001, 5], source: "assumed: the settled post-shift value is the mean over the last this-long of the analysis window (about two periods of the 12 Hz drive-shaft mode)"}
    oscillation_hysteresis: {value: 0.05, unit: "1", range: [0, 1], source: "assumed: oscillation cycles are counted with a dead band of this fraction of the largest deviation from the settled value (Tables 6.2-6.4 count cycles per shift; the seed gives no criterion)"}
    tcu_missed_warn_pct: {value: 1.0, unit: "%", range: [0, 100], source: "assumed: hm440 report flags a shift during which the TCU answered fewer than 99 % of the states (a recorded run): its quality is then the starved TCU's, not the controller's (issue 12: a TCU answering 20 % of the states flared the 2-3 to 265 rad/s)"}
