# Test data: hardware_profiles/ardupilot_sitl_heli.yaml as shipped up to 2026-12-22 (identified from
# ardupilot_heli_sitl_flight.bin; its law gains partly tuned by hand on the firmware, as its
# provenance below says). The rate-loop wrapper's tests on our SITL fly it against
# sitl/apcontrol.py's FIRMWARE_RATE_RESPONSE, the firmware loop that log measured; the shipped
# profile is now the owner's pipeline's (docs/own_helicopter.md).
# Identified profile, written by: heliflight identify tests/data/ardupilot_heli_sitl_flight.bin --base xcell60_wang2019 --out hardware_profiles/ardupilot_sitl_heli.yaml --name ardupilot_sitl_heli --mass-kg 4.54
# Provenance of every model value (machine-readable: the .provenance.json beside this file):
#   physics.mass_kg: given (--mass-kg)
#   physics.z_w_1_s = -2.1936: ardupilot_heli_sitl_flight.bin window 29.767-37.068 s, VAF 100.0 %, 1-sigma 0.0054, confidence high
#   physics.z_col_m_rad_s2 = -102.124: ardupilot_heli_sitl_flight.bin window 29.767-37.068 s, VAF 100.0 %, 1-sigma 0.229, confidence high
#   actuators.collective_deg.trim = 4.54: ardupilot_heli_sitl_flight.bin window 29.767-37.068 s, VAF 100.0 %, 1-sigma 0.0012, confidence high
#   controllers.rateloop.vel_bias_bw_rad_s: design (heliflight/control/rateloop.py parts 3-6, measured on the firmware (docs/identify.md))
#   controllers.rateloop.acc_bias_tau_s: design (heliflight/control/rateloop.py parts 3-6, measured on the firmware (docs/identify.md))
#   controllers.rateloop.rate_max_rad_s: design (heliflight/control/rateloop.py parts 3-6, measured on the firmware (docs/identify.md))
#   controllers.rateloop.ref_smooth_rad_s: design (heliflight/control/rateloop.py parts 3-6, measured on the firmware (docs/identify.md))
#   default_controller: derived (a rate loop was identified: rates output flies the rateloop wrapper)
#   controllers.rateloop.gain[0] = 1.0188: ardupilot_heli_sitl_flight.bin window 19.667-23.627 s, VAF 95.77 %, 1-sigma 0.0227, confidence high
#   controllers.rateloop.wn_rad_s[0] = 29.9807: ardupilot_heli_sitl_flight.bin window 19.667-23.627 s, VAF 95.77 %, 1-sigma 0.7505, confidence high
#   controllers.rateloop.zeta[0] = 0.2504: ardupilot_heli_sitl_flight.bin window 19.667-23.627 s, VAF 95.77 %, 1-sigma 0.0239, confidence medium
#   controllers.rateloop.delay_s[0] = 0.071: ardupilot_heli_sitl_flight.bin window 19.667-23.627 s, VAF 95.77 %, 1-sigma 0.004, confidence high
#   controllers.rateloop.gain[1] = 1.068: ardupilot_heli_sitl_flight.bin window 22.668-26.628 s, VAF 98.8 %, 1-sigma 0.0126, confidence high
#   controllers.rateloop.wn_rad_s[1] = 22.4037: ardupilot_heli_sitl_flight.bin window 22.668-26.628 s, VAF 98.8 %, 1-sigma 0.2182, confidence high
#   controllers.rateloop.zeta[1] = 0.2266: ardupilot_heli_sitl_flight.bin window 22.668-26.628 s, VAF 98.8 %, 1-sigma 0.0096, confidence high
#   controllers.rateloop.delay_s[1] = 0.095: ardupilot_heli_sitl_flight.bin window 22.668-26.628 s, VAF 98.8 %, 1-sigma 0.0022, confidence high
#   controllers.rateloop.*[2]: default (not identified) (no yaw-rate manoeuvre (command excursion > 0.05 rad/s) in the logs)
#   controllers.bbs-do.k_r1: derived (<= the largest attitude gain with 60 deg phase margin around the identified roll/pitch rate loop)
#   controllers.bbs-gpio.k_r1: derived (<= the largest attitude gain with 60 deg phase margin around the identified roll/pitch rate loop)
#   controllers.aflc.rate_loop_tau_s: identified (controllers.rateloop: delay_s + 2 zeta / wn per axis)
#   controllers.aadrc.rate_loop_tau_s: identified (controllers.rateloop: delay_s + 2 zeta / wn per axis)
#   controllers.bbs-do.k_z, k_w, do_lambda[0] = 4.0, 5.0, 5.0: tuned after identify (base 2.6, 3.1, 2.1: the heave loop lost to ArduPilot in SIM_WIND turbulence; docs/identify.md)
#   controllers.zouhuo.c_r = 2.0: tuned after identify (base 4.0: 1-2 Hz limit cycle on the firmware; docs/identify.md)
#   controllers.ppc.k_zeta_1_s = [3.0, 3.0]: tuned after identify (base 6.0: rate commands chatter at the limit on the firmware; docs/identify.md)
#   controllers.aadrc.translation_poles_1_s = [-3.0, -3.0, -3.0, -3.0]: tuned after identify (base -4: its attitude gain 4 a = 16 1/s oscillated at 2.8 Hz into the 1.0 rad/s rate limit, 0.069 m; -3: 0.019 m hover on the firmware; docs/identify.md)
#   controllers.aadrc.eso_bandwidth_pos_rad_s, eso_bandwidth_yaw_rad_s = 10.0, 10.0: tuned after identify (base 50, 25: above 0.5 x the rate loop's wn, tilt failsafe at 0.9 s on the firmware; 10/10 hovers; docs/identify.md)
#   physics.gravity_m_s2: from base xcell60_wang2019 (not identified)
#   physics.inertia_kg_m2: from base xcell60_wang2019 (not identified)
#   physics.a_matrix_1_s: from base xcell60_wang2019 (not identified)
#   physics.b_matrix_1_s2: from base xcell60_wang2019 (not identified)
schema_version: 1
name: firmware_loop_profile
description: identified by `heliflight identify` from ardupilot_heli_sitl_flight.bin (base xcell60_wang2019)
model: wang2019
physics:
  gravity_m_s2: 9.81
  mass_kg: 4.54
  inertia_kg_m2: [0.18, 0.34, 0.28]
  z_w_1_s: -2.1936
  z_col_m_rad_s2: -102.124
  a_matrix_1_s:
  - [-48.1757, 0.0, 0.0]
  - [0.0, -25.5048, 0.0]
  - [0.0, 0.0, -0.9808]
  b_matrix_1_s2:
  - [0.0, 0.0, 1689.5, 0.0]
  - [0.0, 894.5, 0.0, 0.0]
  - [-0.3705, 0.0, 0.0, 135.8]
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
  collective_deg: {min: -3.0, max: 12.0, trim: 4.54}
  cyclic_max_deg: 8.0
  tail_deg: {min: -20.0, max: 20.0, trim: 4.0}
  servo_pwm_us: {min: 1000, max: 2000, trim: 1500}
  channels: {swash1: 1, swash2: 2, swash3: 3, tail: 4}
  reversed: {swash1: false, swash2: false, swash3: false, tail: false}
controllers:
  bbs-gpio:
    k_z: 2.5
    k_w: 3.0
    k_psi: 2.0
    k_r: 2.0
    k_p1: [3.8, 3.9]
    k_v1: [1.3, 1.2]
    k_r1: [5.7, 4.3]
    k_omega1: [13.0, 14.0]
    gpio_gains:
      d1: [10, 49, 118, 159, 114, 34]
      d2: [10, 48, 115, 154, 110, 32]
      d3: [10, 47, 111, 145, 100, 28]
      d4: [11, 53, 134, 188, 140, 43]
      d5: [11, 40, 48]
      d6: [10, 33, 36]
  bbs-do:
    k_z: 4.0
    k_w: 5.0
    k_psi: 3.0
    k_r: 3.0
    k_p1: [3.9, 4.0]
    k_v1: [1.4, 1.3]
    k_r1: [5.7, 4.3]
    k_omega1: [13.2, 14.2]
    do_lambda: [5.0, 2.0, 2.0, 2.5, 4.0, 3.0]
  aflc:
    translation_poles_1_s: [-5.0, -5.0, -5.0, -5.0]
    yaw_poles_1_s: [-5.0, -5.0]
    rate_loop_tau_s: [0.0877, 0.1152, 0.08]
  aadrc:
    translation_poles_1_s: [-3.0, -3.0, -3.0, -3.0]
    yaw_poles_1_s: [-5.0, -5.0]
    eso_bandwidth_pos_rad_s: 10.0
    eso_bandwidth_yaw_rad_s: 10.0
    eso_alpha: 0.5
    eso_delta_pos_m: 0.1
    eso_delta_yaw_rad: 0.02
    rate_loop_tau_s: [0.0877, 0.1152, 0.08]
  zouhuo:
    c_p: 0.5
    c_v: 0.5
    c_r: 2.0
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
    k_zeta_1_s: [3.0, 3.0]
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
    gain: [1.0188, 1.068, 1.0]
    wn_rad_s: [29.9807, 22.4037, 30.0]
    zeta: [0.2504, 0.2266, 0.7]
    delay_s: [0.071, 0.095, 0.05]
    vel_bias_bw_rad_s: 0.3
    acc_bias_tau_s: 1.0
    rate_max_rad_s: [1.0, 1.0, 1.5]
    ref_smooth_rad_s: 4.0
sitl: {servo_delay_s: 0.005, servo_lag_s: 0.015, servo_rate_norm_s: 10.0, gyro_noise_rad_s: 0.015, att_noise_rad: 0.002,
  pos_noise_m: 0.02, pos_noise_gnss_m: 0.5, pos_noise_tau_s: 2.0, vel_noise_m_s: 0.02, vel_noise_gnss_m_s: 0.1,
  accel_noise_m_s2: 0.05, latency_s: 0.03, rate_kp_rp_1_s: 25.0, rate_ki_rp_1_s2: 100.0, rate_kp_yaw_1_s: 12.0,
  rate_ki_yaw_1_s2: 30.0, ang_p_rp_1_s: 4.5, ang_p_yaw_1_s: 4.5, pos_xy_p_1_s: 1.0, vel_xy_p_1_s: 1.5, vel_xy_i_1_s2: 0.5,
  pos_z_p_1_s: 1.0, vel_z_p_1_s: 3.0, vel_z_i_1_s2: 1.5, max_lean_rad: 0.35, wind_n_m_s: 0.0, wind_e_m_s: 0.0, gust_std_m_s: 0.0,
  gust_tau_s: 2.0, drag_area_m2: 0.15}
default_controller: rateloop
