# VARIO Benzin Trainer (23 cc petrol, flybarred, two-blade main rotor) of seed 002: Martini, Leonard,
# Abba, "Robust nonlinear control of a 7 DOF model-scale helicopter under wind gusts using disturbance
# observers", Cutting Edge Robotics 2010 (InTech), Secs. 2 and 5 -- cited below as [M2010]. The model
# is Vilchis' (A. Vilchis, "Modelisation et commande d'helicoptere", PhD thesis, INP Grenoble, 2001;
# platform constants in Vilchis, Brogliato, Dzul, Lozano, "Nonlinear modelling and control of
# helicopters", Automatica 39 (2003) 1583-1596) -- cited as [V2001]; the 7-DOF use of it also in
# Martini, Leonard, Abba, J. Intell. Robot. Syst. (2009) -- [M2009].
# The thesis' full 7-DOF coefficient table is not public in machine-readable form: every number not
# given in [M2010]/[V2001] is marked ESTIMATE with its reasoning. Main-rotor coefficients (k_t, k_v,
# k_q, k_mot, D_vi, hover collective) are DERIVED in heliflight/models/vario2010.py from the rotor
# geometry and the three hover numbers of [M2010].
schema_version: 1
name: vario_martini2010
description: VARIO Benzin Trainer, 7-DOF Euler-Lagrange model with rotor speed state (Martini et al. 2010)
model: vario2010

physics:
  gravity_m_s2: 9.81
  mass_kg: 7.5                        # [V2001] c0 = 7.5 kg (c7 = -m g = -73.58 N)
  inertia_kg_m2: [0.25, 0.60, 0.50]   # ESTIMATE: 7.5 kg, ~1.5 m fuselage + tail boom (Jxx, Jyy, Jzz)
  rotor_inertia_kg_m2: 0.14           # ESTIMATE: 2 blades ~0.2 kg over 0.1..0.9 m + flybar/hub
  air_density_kg_m3: 1.225            # ISA sea level
  rotor_radius_m: 0.9                 # ESTIMATE: VARIO Benzin Trainer kit class, ~1.8 m rotor diameter
  blade_count: 2                      # VARIO Benzin Trainer: two-blade main rotor
  blade_chord_m: 0.06                 # ESTIMATE: typical 60 mm chord of 0.8 m model blades
  blade_lift_slope_1_rad: 5.7         # ESTIMATE: thin-aerofoil value with tip loss (Prouty 1995)
  hover_rotor_speed_rad_s: 130.0      # [M2010] Sec. 5 / Fig. 4: W ~ 130 rad/s in hover
  hover_thrust_n: 77.2                # [M2010] Sec. 2: TM = -77.2 N in hover (weight + downwash drag)
  hover_rotor_torque_nm: 3.66         # [M2010] Sec. 2: CM = 3.66 N m in hover
  hub_stiffness_nm_rad: [50.0, 50.0]  # ESTIMATE: k_a, k_b (Table 1) of a two-blade hub with dampers
  hub_height_m: 0.25                  # ESTIMATE: zM, rotor hub above CG
  flap_rate_lag_s: 0.04               # ESTIMATE: tau_f = 16/(Lock 3 * 130 rad/s), flybar lag (Mettler 2003)
  tail_arm_m: 1.05                    # ESTIMATE: xT, 0.9 m rotor radius + 0.15 m tail rotor radius
  tail_thrust_n_s2_rad: 4.8e-3        # ESTIMATE: blade element, R 0.15 m, c 0.03 m, 2 blades, gear 4.5
  tail_inflow_n_s_m: 0.0106           # ESTIMATE: same tail rotor, rho a b c R^2 n / 4
  fuselage_drag_kg_m: [0.03, 0.12, 0.18]  # ESTIMATE: 0.5 rho Cd A with frontal/side/top areas 0.05/0.2/0.3 m^2

# Input deviations from hover trim [dcol, dlon, dlat, dped] (rad). ESTIMATE: main collective -2..+12 deg
# around the ~5.1 deg hover pitch, cyclic +-8 deg, tail +-20 deg (typical RC travel).
limits:
  input_min_rad: [-0.12, -0.14, -0.14, -0.35]
  input_max_rad: [0.12, 0.14, 0.14, 0.35]

envelope:
  max_tilt_rad: 0.5
  max_rate_rad_s: 3.0
  max_speed_m_s: 6.0
  geofence_north_m: [-50.0, 50.0]
  geofence_east_m: [-50.0, 50.0]
  altitude_m: [-1.0, 30.0]

actuators:                            # ESTIMATE: VARIO mechanics (120-deg CCPM swashplate retrofit)
  swashplate: H3-120
  collective_deg: {min: -2.0, max: 12.0, trim: 5.1}
  cyclic_max_deg: 8.0
  tail_deg: {min: -20.0, max: 20.0, trim: -1.0}
  servo_pwm_us: {min: 1000, max: 2000, trim: 1500}
  channels: {swash1: 1, swash2: 2, swash3: 3, tail: 4}
  reversed: {swash1: false, swash2: false, swash3: false, tail: false}

# Hover linearisation of heliflight/models/vario2010.py in the seed-000 form (rotor speed held at trim),
# COMPUTED NUMERICALLY by heliflight.models.vario2010.hover_linearisation (central differences);
# tests/test_vario_plant.py checks these numbers against the model.
linear_model:
  gravity_m_s2: 9.81
  mass_kg: 7.5
  inertia_kg_m2: [0.25, 0.60, 0.50]
  z_w_1_s: -2.935
  z_col_m_rad_s2: -229.1628
  a_matrix_1_s:
    - [-11.0847, 0.0, 0.0]
    - [0.0, -4.6186, 0.0]
    - [0.0, 0.0, -3.0386]
  b_matrix_1_s2:
    - [0.0, 0.0, 277.1175, 0.0]
    - [0.0, 115.4656, 0.0, 0.0]
    - [-81.347, 0.0, 0.0, 170.3668]

controllers:
  # [M2010] Sec. 5: AFLC gains by pole placement, 4 poles at -10 (translation), 2 at -5 (yaw).
  aflc:
    translation_poles_1_s: [-10.0, -10.0, -10.0, -10.0]
    yaw_poles_1_s: [-5.0, -5.0]
  # [M2010] Sec. 5: AADRC = the same poles + ESO bandwidths 50 rad/s (x, y, z) and 25 rad/s (yaw),
  # alpha = 0.5, delta = 0.1 (x, y, z) and 0.02 (yaw). Measured: with +-10 % parameter error 1 of 6
  # seeds diverges at 50 rad/s; 20 / 10 rad/s flies them (heliflight/control/aadrc.py).
  aadrc:
    translation_poles_1_s: [-10.0, -10.0, -10.0, -10.0]
    yaw_poles_1_s: [-5.0, -5.0]
    eso_bandwidth_pos_rad_s: 50.0
    eso_bandwidth_yaw_rad_s: 25.0
    eso_alpha: 0.5
    eso_delta_pos_m: 0.1
    eso_delta_yaw_rad: 0.02
  # seed-000 laws on the VARIO through the linear_model above; gains: see tests/test_vario_bbs.py
  bbs-gpio:
    k_z: 2.5
    k_w: 3.0
    k_psi: 2.0
    k_r: 2.0
    k_p1: [3.8, 3.9]
    k_v1: [1.3, 1.2]
    k_r1: [10.0, 9.5]
    k_omega1: [13.0, 14.0]
    gpio_gains:
      d1: [10, 49, 118, 159, 114, 34]
      d2: [10, 48, 115, 154, 110, 32]
      d3: [10, 47, 111, 145, 100, 28]
      d4: [11, 53, 134, 188, 140, 43]
      d5: [11, 40, 48]
      d6: [10, 33, 36]
  bbs-do:
    k_z: 2.6
    k_w: 3.1
    k_psi: 3.0
    k_r: 3.0
    k_p1: [3.9, 4.0]
    k_v1: [1.4, 1.3]
    k_r1: [10.1, 9.6]
    k_omega1: [13.2, 14.2]
    do_lambda: [2.1, 2.0, 2.0, 2.5, 4.0, 3.0]
  # seed-001 law (Zou & Huo 2016) with its Sec. 5 gains, unchanged (as on the X-Cell profile);
  # measured on this plant: martini-gust-0.5 RMS 86 mm, wang2019 186 mm.
  zouhuo:
    c_p: 0.5
    c_v: 0.5
    c_r: 4.0
    b_r: 0.2
    c_psi: 1.0
    c_omega: 15.0
    k_eta: 4.0
    l_eta: 1.0
    alpha_eta: 4.0
    beta_eta: 4.0
    epsilon: 0.1
    sigma_m_s2: [1.0, 1.0, 1.0]
    varsigma_nm: [0.1, 0.1, 0.1]
    filter_omega_rad_s: 30.0
    filter_zeta: 0.9
  # Seed 003 law (heliflight/control/ppc.py) through this profile's linear_model: the X-Cell's ppc
  # gains, unchanged. Measured on martini-gust-0.5: RMS 26 mm, max |e|/rho 0.20, no saturation.
  ppc:
    rho0_m: [2.0, 2.0, 2.0]
    rho_inf_m: [0.6, 0.6, 0.6]
    rho_decay_1_s: 0.3
    rho0_yaw_rad: 0.5
    rho_inf_yaw_rad: 0.15
    k_p_1_s: [1.0, 1.0, 1.2]
    k_v_1_s: [2.0, 2.0, 3.0]
    k_zeta_1_s: [6.0, 6.0]
    k_psi_1_s: 1.5
    k_omega_1_s: [15.0, 15.0, 8.0]
    rbf_nodes: 7
    rbf_span: 2.0
    rbf_width: 2.0
    rbf_gamma_v: 2.0
    rbf_sigma_v: 0.1
    rbf_gamma_omega: 0.5
    rbf_sigma_omega: 0.1
    do_lambda_v_1_s: [2.0, 2.0, 2.0]
    do_lambda_omega_1_s: [2.0, 2.0, 2.0]
    filter_omega_rad_s: 30.0
    max_tilt_rad: 0.5
    max_rate_rad_s: 2.0
