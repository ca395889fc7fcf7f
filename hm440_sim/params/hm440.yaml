# hm440 plant parameters: every number the physics uses, with its unit and source.
#
# Source codes: "Table 3.1" etc. are the seed dissertation (Samanuhut 2011,
# ../shared/seed); "(3.8)" is a seed equation. "assumed: ..." marks a value the
# seed does not give, with the reason it was chosen (see docs/model.md).
# Angles inside curve fits are in degrees because the seed's fits are (see
# engine.throttle_*): everything else is SI.

engine:
  max_air_flow:            {value: 0.1843,   unit: kg/s,  source: "Table 3.1 MAX"}
  pressure_atmospheric:    {value: 101300.0, unit: Pa,    source: "Table 3.1 P_atm"}
  temperature_manifold:    {value: 300.0,    unit: K,     source: "Table 3.1 T_m"}
  volume_manifold:         {value: 0.0027,   unit: m^3,   source: "Table 3.1 V_m"}
  gas_constant_air:        {value: 286.0,    unit: J/(kg*K), source: "Table 3.1 R"}
  displacement:            {value: 0.0038,   unit: m^3,   source: "Table 3.1 V_e"}
  fuel_time_constant:      {value: 0.05,     unit: s,     source: "Table 3.1 tau_f"}
  inertia_engine:          {value: 0.087,    unit: kg*m^2, source: "Table 3.1 I_e"}
  inertia_pump:            {value: 0.058,    unit: kg*m^2, source: "Table 3.1 I_p (lumped with the engine, 3.11)"}
  torque_constant:         {value: 498636.0, unit: J/kg,  source: "Table 3.1 c_T (T_i = c_T * m_dot_ao / omega_e, 3.13)"}
  throttle_gain:           {value: 1.14459,  unit: deg/deg, source: "(3.3) TC = 1 - cos(1.14459*alpha - 1.06), argument in degrees"}
  throttle_offset:         {value: 1.06,     unit: deg,   source: "(3.3)"}
  throttle_full_open:      {value: 79.46,    unit: deg,   source: "(3.3) TC = 1 above this angle"}
  pressure_ratio_gain:     {value: 9.0,      unit: "1",   source: "(3.4) PRI = 1 - exp(9*(P_m/P_atm - 1))"}
  # (3.8) eta_vol = (a1*w + a0)*m_a^2 + (b1*w + b0)*m_a + (c1*w + c0), m_a in kg, w in rad/s
  volumetric_a1:           {value: 24.5,     unit: 1/(kg^2*rad/s), source: "(3.8)"}
  volumetric_a0:           {value: -31000.0, unit: 1/kg^2, source: "(3.8)"}
  volumetric_b1:           {value: -0.167,   unit: 1/(kg*rad/s), source: "(3.8)"}
  volumetric_b0:           {value: 222.0,    unit: 1/kg,  source: "(3.8)"}
  volumetric_c1:           {value: 8.1e-4,   unit: 1/(rad/s), source: "(3.8)"}
  volumetric_c0:           {value: 0.352,    unit: "1",   source: "(3.8)"}
  friction_viscous:        {value: 0.1056,   unit: N*m/(rad/s), source: "(3.12) T_f = 0.1056*w + 15.10"}
  friction_static:         {value: 15.10,    unit: N*m,   source: "(3.12)"}
  air_fuel_best:           {value: 13.5,     unit: "1",   source: "(3.14) AFI = cos(7.3834*(A/F - 13.5)), argument in degrees"}
  air_fuel_gain:           {value: 7.3834,   unit: deg,   source: "(3.14)"}
  spark_exponent:          {value: 2.875,    unit: "1",   source: "(3.15) SI = cos(SA - MBT)^2.875, angle in degrees"}
  delay_intake_to_torque:  {value: 5.48,     unit: rad,   source: "(3.16) dt_it = 5.48 / omega_e"}
  delay_spark_to_torque:   {value: 1.30,     unit: rad,   source: "(3.17) dt_st = 1.30 / omega_e"}
  omega_min_for_delay:     {value: 5.0,      unit: rad/s, source: "assumed: caps the delays (3.16-3.17) at 1.1 s so a stalling engine keeps a finite history"}

converter:
  # (3.18) converter mode, speed ratio below ratio_coupling:
  #   T_p = p_ee*we^2 + p_et*we*wt + p_tt*wt^2 ; T_t = t_ee*we^2 + t_et*we*wt + t_tt*wt^2
  pump_ee:     {value: 3.4325e-3,  unit: N*m/(rad/s)^2, source: "(3.18)"}
  pump_et:     {value: 2.2210e-3,  unit: N*m/(rad/s)^2, source: "(3.18)"}
  pump_tt:     {value: -4.6041e-3, unit: N*m/(rad/s)^2, source: "(3.18)"}
  turbine_ee:  {value: 5.7656e-3,  unit: N*m/(rad/s)^2, source: "(3.18)"}
  turbine_et:  {value: 0.3107e-3,  unit: N*m/(rad/s)^2, source: "(3.18)"}
  turbine_tt:  {value: -5.4323e-3, unit: N*m/(rad/s)^2, source: "(3.18)"}
  # (3.19) coupling mode: T_p = T_t = c_ee*we^2 + c_et*we*wt + c_tt*wt^2
  coupling_ee: {value: -6.7644e-3, unit: N*m/(rad/s)^2, source: "(3.19)"}
  coupling_et: {value: 32.0084e-3, unit: N*m/(rad/s)^2, source: "(3.19)"}
  coupling_tt: {value: -25.2441e-3, unit: N*m/(rad/s)^2, source: "(3.19)"}
  ratio_coupling: {value: 0.9, unit: "1", source: "(3.18)-(3.19) mode boundary w_t/w_p = 0.9"}
  inertia_turbine: {value: 0.05623, unit: kg*m^2, source: "Table 3.1 I_t (turbine-chain lumped)"}

gearset:
  teeth_sun1:    {value: 26, unit: "1", source: "Table 4.2 N_S1"}
  teeth_ring1:   {value: 62, unit: "1", source: "Table 4.2 N_R1"}
  teeth_pinion1: {value: 18, unit: "1", source: "Table 4.2 N_P1"}
  teeth_sun2:    {value: 42, unit: "1", source: "Table 4.2 N_S2"}
  teeth_ring2:   {value: 74, unit: "1", source: "Table 4.2 N_R2"}
  teeth_pinion2: {value: 16, unit: "1", source: "Table 4.2 N_P2"}
  radius_sun1:    {value: 0.019786, unit: m, source: "Table 4.2 R_S1"}
  radius_ring1:   {value: 0.047182, unit: m, source: "Table 4.2 R_R1"}
  radius_pinion1: {value: 0.013698, unit: m, source: "Table 4.2 R_P1"}
  radius_sun2:    {value: 0.031962, unit: m, source: "Table 4.2 R_S2"}
  radius_ring2:   {value: 0.056314, unit: m, source: "Table 4.2 R_R2"}
  radius_pinion2: {value: 0.012176, unit: m, source: "Table 4.2 R_P2"}
  inertia_sun1:            {value: 0.00102,   unit: kg*m^2, source: "Table 4.2 I_S1"}
  inertia_sun2:            {value: 0.00452,   unit: kg*m^2, source: "Table 4.2 I_S2"}
  inertia_carrier1_ring2:  {value: 0.00902,   unit: kg*m^2, source: "Table 4.2 I_C1R2"}
  inertia_carrier2_ring1:  {value: 0.005806,  unit: kg*m^2, source: "Table 4.2 I_C2R1"}
  inertia_pinion1:         {value: 6.7295e-6, unit: kg*m^2, source: "Table 4.2 I_P1"}
  inertia_pinion2:         {value: 4.7637e-6, unit: kg*m^2, source: "Table 4.2 I_P2"}
  mass_pinion1:  {value: 0.060967, unit: kg, source: "Table 4.2 m_P1"}
  mass_pinion2:  {value: 0.053199, unit: kg, source: "Table 4.2 m_P2"}
  count_pinion1: {value: 4, unit: "1", source: "Table 4.2 n_1"}
  count_pinion2: {value: 4, unit: "1", source: "Table 4.2 n_2"}
  radius_tolerance: {value: 1.0e-3, unit: "1", source: "assumed: relative mismatch allowed between radii and tooth counts (Table 4.2 radii are tooth counts times a 1.522 mm module, rounded)"}

friction:
  # Stribeck-type friction coefficient mu = A + B*exp(-C*|dw|) (6.11), nominal values.
  mu_a: {value: 0.0631, unit: "1",     source: "(6.11) A"}
  mu_b: {value: 0.0504, unit: "1",     source: "(6.11) B"}
  mu_c: {value: 0.033,  unit: s/rad,   source: "(6.11) C"}
  capture_tolerance: {value: 1.0e-3, unit: rad/s, source: "section 4.5 dw_tol; 0.001 rad/s as the seed's classical model (4.77)"}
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
      radius:  {value: 0.07, unit: m, source: "assumed: r*n = 0.42 m gives 454 N*m at 1000 kPa, 1.9x the stall turbine torque C1 carries in 1st (DESIGN.md section 3)"}
      surfaces: {value: 6, unit: "1", source: "assumed: with radius, see above"}
      area:    {value: 9.5411e-3, unit: m^2, source: "Table 4.3 A_C (one actuator size for every element: assumed)"}
    c2:
      connects: {value: [turbine, carrier1_ring2], unit: "-", source: "(4.106) dw = w_t - w_C1R2"}
      kind:    {value: clutch, unit: "-", source: "section 4.8 (4.107): two-way"}
      radius:  {value: 0.07, unit: m, source: "assumed: r*n = 0.42 m; chapter 6 builds ~400 kPa in the torque phase and locks near 1000 kPa, peak C2 torque ~145 N*m (DESIGN.md section 3)"}
      surfaces: {value: 6, unit: "1", source: "assumed: with radius"}
      area:    {value: 9.5411e-3, unit: m^2, source: "Table 4.3 A_C"}
    c3:
      connects: {value: [turbine, sun1], unit: "-", source: "(4.110) dw = w_t - w_S1"}
      kind:    {value: sprag_negative, unit: "-", source: "section 4.8 (4.111): C3 is one-way, T_cap+ = 0"}
      radius:  {value: 0.07, unit: m, source: "assumed: same pack as C1/C2"}
      surfaces: {value: 6, unit: "1", source: "assumed: same pack as C1/C2"}
      area:    {value: 9.5411e-3, unit: m^2, source: "Table 4.3 A_C"}
    c4:
      connects: {value: [case, sun1], unit: "-", source: "(4.114) dw = -w_S1"}
      kind:    {value: clutch, unit: "-", source: "section 4.8 (4.115): two-way"}
      radius:  {value: 0.07, unit: m, source: "assumed: holds the sun-1 reaction (0.295 x turbine torque) in 4th at ~150 kPa, matching the 140-300 kPa of chapter 6"}
      surfaces: {value: 6, unit: "1", source: "assumed: with radius"}
      area:    {value: 9.5411e-3, unit: m^2, source: "Table 4.3 A_C"}
    b12:
      connects: {value: [case, sun2], unit: "-", source: "(4.117) dw = -w_S2"}
      kind:    {value: band, unit: "-", source: "section 4.8 (4.118) and (4.79)"}
      radius:  {value: 0.09, unit: m, source: "assumed: drum radius (DESIGN.md section 3); 817 N*m energizing at 1000 kPa vs ~450 N*m sun-2 reaction at stall in 1st"}
      surfaces: {value: 1, unit: "1", source: "assumed: a band has one friction surface, n = 1 in (4.79)"}
      area:    {value: 9.5411e-3, unit: m^2, source: "Table 4.3 A_C"}
      wrap_angle: {value: 5.9, unit: rad, source: "assumed: 340 deg wrap (DESIGN.md section 3)"}
      energizing: {value: 1, unit: "1", source: "assumed: band anchored so the drive reaction on sun-2 (T > 0 with dw = -w_S2, 4.117) self-energizes"}
    br:
      connects: {value: [case, carrier1_ring2], unit: "-", source: "(4.70): B_R acts on carrier-1/ring-2; dw = -w_C1R2 by analogy with (4.117)"}
      kind:    {value: band, unit: "-", source: "(4.70) B_R holds carrier-1/ring-2; modelled like B12"}
      radius:  {value: 0.12, unit: m, source: "assumed: the reverse reaction on carrier-1 is 3.39x turbine torque (~780 N*m at stall); 0.12 m gives 1090 N*m at 1000 kPa"}
      surfaces: {value: 1, unit: "1", source: "assumed: band, n = 1"}
      area:    {value: 9.5411e-3, unit: m^2, source: "Table 4.3 A_C"}
      wrap_angle: {value: 5.9, unit: rad, source: "assumed: as B12"}
      energizing: {value: -1, unit: "1", source: "assumed: the reverse-gear reaction on carrier-1 is negative (dw = -w_C1R2)"}

hydraulics:
  # Spool valve, orifice, return spring and wave spring (4.71-4.76, Table 4.3).
  return_spring_rate:   {value: 111400.0,  unit: N/m,  source: "Table 4.3 k_C"}
  return_spring_stroke: {value: 2.941e-3,  unit: m,    source: "Table 4.3 x_Cstk"}
  stroke_max:           {value: 4.611e-3,  unit: m,    source: "Table 4.3 x_Cmax"}
  wave_spring_rate:     {value: 5408.0e3,  unit: N/m,  source: "Table 4.3 k_w"}
  orifice_area:         {value: 2.6273e-6, unit: m^2,  source: "Table 4.3 A_v^o"}
  fluid_density:        {value: 840.0,     unit: kg/m^3, source: "Table 4.3 rho"}
  discharge_coefficient: {value: 0.61,     unit: "1",  source: "Table 4.3 C_d"}
  line_pressure:        {value: 1.0e6,     unit: Pa,   source: "assumed: Table 4.3 prints 100 kPa, but the seed's own clutch pressures reach ~1000 kPa and the wave spring is fully compressed (x_Cmax) at 1000.4 kPa, so 1000 kPa is the value the figures imply"}
  reservoir_pressure:   {value: 0.0,       unit: Pa,   source: "(4.72) P_r, gauge pressure of the sump"}
  laminar_pressure:     {value: 2000.0,    unit: Pa,   source: "assumed: orifice flow becomes laminar (linear in dP) below this pressure drop; removes the infinite conductance of sqrt(dP) at dP = 0"}
  fast_time_constant:   {value: 0.02,      unit: s,    source: "(6.2) chapter-6 fast actuator tau"}
  capacity_time_constant: {value: 0.02,    unit: s,    source: "assumed: section 5.1 uses 'only a first-order filter' on torque capacity without a value; the chapter-6 actuator's tau is used"}

driveline:
  shaft_stiffness:  {value: 6742.0, unit: N*m/rad, source: "Table 3.2 k"}
  mass_vehicle:     {value: 1644.0, unit: kg,      source: "Table 3.2 m_V"}
  mass_load:        {value: 125.0,  unit: kg,      source: "Table 3.2 m_l"}
  wheel_radius:     {value: 0.31,   unit: m,       source: "Table 3.2 r"}
  final_drive_ratio: {value: 2.84,  unit: "1",     source: "Table 3.2 R_FD"}
  road_load_constant:  {value: 158.2,    unit: N,          source: "(3.27) T_L = (158.2 + 4.479e-2*V_kmh^2)*r"}
  road_load_quadratic: {value: 4.479e-2, unit: N/(km/h)^2, source: "(3.27)"}

observer:
  # Modified Thau observer (6.69)-(6.77): the mechanism's velocities and the drive-shaft
  # torque, driven by the classical friction model f_2 (4.77) with capacities from the
  # TCU's own pressure commands, corrected by the measured speeds.
  speed_tolerance:  {value: 1.0,   unit: rad/s, source: "assumed: the linear band of f_2 (4.77); the seed's 1e-3 rad/s band is far too stiff to integrate at the observer's rate (slope T_cap/tol over the turbine inertia)"}
  velocity_gain:    {value: 200.0, unit: 1/s,   source: "assumed: output injection K on each measured velocity (eigenvalues of A - KC near -200 1/s, 6.67)"}
  shaft_torque_gain: {value: 2.0e4, unit: N*m/rad, source: "assumed: correction of the drive-shaft torque estimate from the wheel-speed error"}
  substeps:         {value: 10,    unit: "1",   source: "assumed: explicit Euler substeps per update; keeps (T_cap/tol) dt / I_t below 1"}

solver:
  time_step:   {value: 1.0e-3, unit: s, source: "assumed: RK4 step, one per 1 kHz control step; the fastest modes (hydraulic laminar region ~9 ms, shaft with a slipping clutch ~40 Hz) are resolved, and against 0.25 ms the seed-5.3 output torque differs by 0.5 % of its peak (docs/model.md)"}
  output_step: {value: 1.0e-3, unit: s, source: "assumed: trace sample period (1 kHz, the ROS control rate)"}
