# Identified profile, written by: heliflight identify RUNDIR/identify_flight/run/logs/00000001.BIN --base ardupilot_sitl_heli --out hardware_profiles/ardupilot_sitl_heli_act.yaml --output actuators --name ardupilot_sitl_heli_act --mass-kg 4.54
# Provenance of every model value (machine-readable: the .provenance.json beside this file):
#   physics.mass_kg: given (--mass-kg)
#   physics.z_w_1_s = -2.2453: 00000001.BIN window 50.095-58.495 s, VAF 99.01 %, 1-sigma 0.0496, confidence high
#   physics.z_col_m_rad_s2 = -418.696: 00000001.BIN window 50.095-58.495 s, VAF 99.01 %, 1-sigma 5.976, confidence high
#   actuators.collective_deg.trim = 6.004: 00000001.BIN window 50.095-58.495 s, VAF 99.01 %, 1-sigma 0.0016, confidence high
#   physics.a_matrix_1_s[0][0] = -79.65: 00000001.BIN window 24.334-41.134 s, VAF 85.21 %, 1-sigma 8.925, confidence medium, validation VAF 77.63 %
#   physics.b_matrix_1_s2[0][2] = 2031.9: 00000001.BIN window 24.334-41.134 s, VAF 85.21 %, 1-sigma 234.2, confidence medium, validation VAF 77.63 %
#   physics.a_matrix_1_s[1][1] = -128.55: 00000001.BIN window 24.775-41.174 s, VAF 94.84 %, 1-sigma 8.41, confidence medium, validation VAF 90.89 %
#   physics.b_matrix_1_s2[1][1] = 3392.96: 00000001.BIN window 24.775-41.174 s, VAF 94.84 %, 1-sigma 227.23, confidence medium, validation VAF 90.89 %
#   physics.a_matrix_1_s[2][2] = -3.271: 00000001.BIN window 40.615-47.975 s, VAF 98.97 %, 1-sigma 0.289, confidence medium, validation VAF 98.53 %
#   physics.b_matrix_1_s2[2][3] = 208.26: 00000001.BIN window 40.615-47.975 s, VAF 98.97 %, 1-sigma 18.99, confidence medium, validation VAF 98.53 %
#   actuators.tail_deg.trim = 3.282: 00000001.BIN window 40.615-47.975 s, VAF 98.97 %, 1-sigma 0.017, confidence medium
#   controllers.rateloop.wn_rad_s = [29.3276, 24.9586, 19.6284]: identified (the servo -> rate fits above (physics.b_matrix_1_s2 entries' servo_to_rate))
#   controllers.rateloop.zeta = [0.1841, 0.0971, 3.0]: identified (the servo -> rate fits above (physics.b_matrix_1_s2 entries' servo_to_rate))
#   controllers.rateloop.delay_s = [0.065, 0.083, 0.051]: identified (the servo -> rate fits above (physics.b_matrix_1_s2 entries' servo_to_rate))
#   controllers.rateloop.servo_gain_rad_s_per_rad = [25.51, 26.394, 63.661]: identified (the servo -> rate fits above (physics.b_matrix_1_s2 entries' servo_to_rate))
#   controllers.rateloop.servo_bias_rad_s = [-0.0, 0.0083, 0.0]: identified (the servo -> rate fits above (physics.b_matrix_1_s2 entries' servo_to_rate))
#   controllers.bbs-do.k_r1: derived (<= the largest attitude gain with 60 deg phase margin around the identified servo -> rate loop)
#   controllers.bbs-gpio.k_r1: derived (<= the largest attitude gain with 60 deg phase margin around the identified servo -> rate loop)
#   servo_delay_s = 0.083: identified (not a profile key) (the largest per-axis delay of the servo -> rate fits)
#   controllers.rateloop.ref_smooth_z_rad_s: derived (= controllers.bbs-do.k_w: the vertical reference smoothed at the heave loop's inner bandwidth (heliflight/identify/design.py))
#   controllers.bbs-do.k_z: derived (heave delay 20 ms, 60 deg phase margin: k_w = (90 - PM) deg / T, k_z = k_w / 2, DO = k_w / 2 (heliflight/identify/design.py))
#   controllers.bbs-do.k_w: derived (heave delay 20 ms, 60 deg phase margin: k_w = (90 - PM) deg / T, k_z = k_w / 2, DO = k_w / 2 (heliflight/identify/design.py))
#   controllers.bbs-do.do_lambda[0]: derived (heave delay 20 ms, 60 deg phase margin: k_w = (90 - PM) deg / T, k_z = k_w / 2, DO = k_w / 2 (heliflight/identify/design.py))
#   controllers.bbs-gpio.k_z: derived (heave delay 20 ms, 60 deg phase margin: k_w = (90 - PM) deg / T, k_z = k_w / 2, DO = k_w / 2 (heliflight/identify/design.py))
#   controllers.bbs-gpio.k_w: derived (heave delay 20 ms, 60 deg phase margin: k_w = (90 - PM) deg / T, k_z = k_w / 2, DO = k_w / 2 (heliflight/identify/design.py))
#   physics.gravity_m_s2: from base ardupilot_sitl_heli (not identified) (a constant of the site, not fitted)
#   physics.inertia_kg_m2: from base ardupilot_sitl_heli (not identified) (not observable from these logs: the fits see rate per unit of input (B = torque / inertia), never torque and inertia apart)
schema_version: 1
name: ardupilot_sitl_heli_act
description: identified by `heliflight identify` from 00000001.BIN (base ardupilot_sitl_heli)
model: wang2019
physics:
  gravity_m_s2: 9.81
  mass_kg: 4.54
  inertia_kg_m2: [0.18, 0.34, 0.28]
  z_w_1_s: -2.2453
  z_col_m_rad_s2: -418.696
  a_matrix_1_s:
  - [-79.65, 0.0, 0.0]
  - [0.0, -128.55, 0.0]
  - [0.0, 0.0, -3.271]
  b_matrix_1_s2:
  - [0.0, 0.0, 2031.9, 0.0]
  - [0.0, 3392.96, 0.0, 0.0]
  - [-0.3705, 0.0, 0.0, 208.26]
limits:
  input_min_rad: [-0.14, -0.14, -0.14, -0.35]
  input_max_rad: [0.12, 0.14, 0.14, 0.35]
envelope:
  max_tilt_rad: 0.6
  max_rate_rad_s: 3.0
  max_speed_m_s: 8.0
  geofence_north_m: [-60.0, 60.0]
  geofence_east_m: [-60.0, 60.0]
  altitude_m: [-1.0, 40.0]
actuators:
  swashplate: H3-120
  collective_deg: {min: -3.0, max: 12.0, trim: 6.004}
  cyclic_max_deg: 8.0
  tail_deg: {min: -20.0, max: 20.0, trim: 3.282}
  servo_pwm_us: {min: 1000, max: 2000, trim: 1500}
  channels: {swash1: 1, swash2: 2, swash3: 3, tail: 4}
  reversed: {swash1: false, swash2: false, swash3: false, tail: false}
controllers:
  bbs-gpio:
    k_z: 8.73
    k_w: 17.45
    k_psi: 2.0
    k_r: 2.0
    k_p1: [3.8, 3.9]
    k_v1: [1.3, 1.2]
    k_r1: [4.6, 3.8]
    k_omega1: [13.0, 14.0]
    gpio_gains:
      d1: [10, 49, 118, 159, 114, 34]
      d2: [10, 48, 115, 154, 110, 32]
      d3: [10, 47, 111, 145, 100, 28]
      d4: [11, 53, 134, 188, 140, 43]
      d5: [11, 40, 48]
      d6: [10, 33, 36]
  bbs-do:
    k_z: 8.73
    k_w: 17.45
    k_psi: 3.0
    k_r: 3.0
    k_p1: [3.9, 4.0]
    k_v1: [1.4, 1.3]
    k_r1: [4.6, 3.8]
    k_omega1: [13.2, 14.2]
    do_lambda: [8.72, 2.0, 2.0, 2.5, 4.0, 3.0]
  aflc:
    translation_poles_1_s: [-5.0, -5.0, -5.0, -5.0]
    yaw_poles_1_s: [-5.0, -5.0]
    rate_loop_tau_s: [0.1106, 0.1334, 0.1084]
  aadrc:
    translation_poles_1_s: [-4.0, -4.0, -4.0, -4.0]
    yaw_poles_1_s: [-5.0, -5.0]
    eso_bandwidth_pos_rad_s: 8
    eso_bandwidth_yaw_rad_s: 5
    eso_alpha: 0.5
    eso_delta_pos_m: 0.1
    eso_delta_yaw_rad: 0.02
    rate_loop_tau_s: [0.1106, 0.1334, 0.1084]
  zouhuo:
    c_p: 0.5
    c_v: 0.5
    c_r: 3.8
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
  ppc:
    rho0_m: [2.0, 2.0, 2.0]
    rho_inf_m: [0.6, 0.6, 0.6]
    rho_decay_1_s: 0.3
    rho0_yaw_rad: 0.5
    rho_inf_yaw_rad: 0.15
    k_p_1_s: [1.0, 1.0, 1.2]
    k_v_1_s: [2.0, 2.0, 3.0]
    k_zeta_1_s: [3.8, 3.8]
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
  rateloop:
    law: bbs-do
    gain: [1.0, 1.0, 1.0]
    wn_rad_s: [29.3276, 24.9586, 19.6284]
    zeta: [0.1841, 0.0971, 3.0]
    delay_s: [0.065, 0.083, 0.051]
    rate_max_rad_s: [1.0, 1.0, 1.5]
    ref_smooth_rad_s: 5.78
    acc_bias_tau_s: 0.692
    vel_bias_bw_rad_s: 0.325
    ref_smooth_z_rad_s: 17.45
    servo_gain_rad_s_per_rad: [25.51, 26.394, 63.661]
    servo_bias_rad_s: [-0.0, 0.0083, 0.0]
sitl: {servo_delay_s: 0.005, servo_lag_s: 0.015, servo_rate_norm_s: 10.0, gyro_noise_rad_s: 0.015, att_noise_rad: 0.002,
  pos_noise_m: 0.02, pos_noise_gnss_m: 0.5, pos_noise_tau_s: 2.0, vel_noise_m_s: 0.02, vel_noise_gnss_m_s: 0.1,
  accel_noise_m_s2: 0.05, latency_s: 0.03, rate_kp_rp_1_s: 25.0, rate_ki_rp_1_s2: 100.0, rate_kp_yaw_1_s: 12.0,
  rate_ki_yaw_1_s2: 30.0, ang_p_rp_1_s: 4.5, ang_p_yaw_1_s: 4.5, pos_xy_p_1_s: 1.0, vel_xy_p_1_s: 1.5, vel_xy_i_1_s2: 0.5,
  pos_z_p_1_s: 1.0, vel_z_p_1_s: 3.0, vel_z_i_1_s2: 1.5, max_lean_rad: 0.35, wind_n_m_s: 0.0, wind_e_m_s: 0.0, gust_std_m_s: 0.0,
  gust_tau_s: 2.0, drag_area_m2: 0.15}
default_controller: rateloop
