# The starting profile of the firmware's built-in helicopter for the owner's pipeline
# (docs/own_helicopter.md): hardware_profiles/ardupilot_sitl_heli.yaml is what
#   python tools/firmware_json_pipeline.py --airframe builtin --base hardware_profiles/start/ardupilot_sitl_heli.yaml --mass-kg 4.54
# wrote (its ident.yaml, --name ardupilot_sitl_heli). Physics, actuators and envelope are the ones
# identified before from tests/data/ardupilot_heli_sitl_flight.bin (A, B and inertia: the X-Cell's,
# not identified); controllers: xcell60_wang2019's, nothing tuned. Not globbed as a profile.
# sitl.servo_delay_s is the helicopter's 50 ms servo buffer; the shipped profile was made when it
# still said 0.005 (the X-Cell's): with the firmware's default rate gains the first flight's
# predicted loop then had 25-32 ms of delay against ~85 ms flown, and the identification flight
# tripped the tilt failsafe at 22 s; with 0.05 it completes (docs/own_helicopter.md).
schema_version: 1
name: ardupilot_sitl_heli_start
description: 'the firmware''s built-in helicopter (SIM_Helicopter) as an owner describes
  it before its first flight with heliflight: mass, channels, envelope and heave from
  ArduPilot''s own log; every law''s gains the paper''s (xcell60_wang2019)'
model: wang2019
physics:
  gravity_m_s2: 9.81
  mass_kg: 4.54
  inertia_kg_m2:
  - 0.18
  - 0.34
  - 0.28
  z_w_1_s: -2.1936
  z_col_m_rad_s2: -102.124
  a_matrix_1_s:
  - - -48.1757
    - 0.0
    - 0.0
  - - 0.0
    - -25.5048
    - 0.0
  - - 0.0
    - 0.0
    - -0.9808
  b_matrix_1_s2:
  - - 0.0
    - 0.0
    - 1689.5
    - 0.0
  - - 0.0
    - 894.5
    - 0.0
    - 0.0
  - - -0.3705
    - 0.0
    - 0.0
    - 135.8
limits:
  input_min_rad:
  - -0.14
  - -0.14
  - -0.14
  - -0.35
  input_max_rad:
  - 0.12
  - 0.14
  - 0.14
  - 0.35
envelope:
  max_tilt_rad: 0.6
  max_rate_rad_s: 3.0
  max_speed_m_s: 8.0
  geofence_north_m:
  - -60.0
  - 60.0
  geofence_east_m:
  - -60.0
  - 60.0
  altitude_m:
  - -1.0
  - 40.0
actuators:
  swashplate: H3-120
  collective_deg:
    min: -3.0
    max: 12.0
    trim: 4.54
  cyclic_max_deg: 8.0
  tail_deg:
    min: -20.0
    max: 20.0
    trim: 4.0
  servo_pwm_us:
    min: 1000
    max: 2000
    trim: 1500
  channels:
    swash1: 1
    swash2: 2
    swash3: 3
    tail: 4
  reversed:
    swash1: false
    swash2: false
    swash3: false
    tail: false
controllers:
  bbs-gpio:
    k_z: 2.5
    k_w: 3.0
    k_psi: 2.0
    k_r: 2.0
    k_p1:
    - 3.8
    - 3.9
    k_v1:
    - 1.3
    - 1.2
    k_r1:
    - 10.0
    - 9.5
    k_omega1:
    - 13.0
    - 14.0
    gpio_gains:
      d1:
      - 10
      - 49
      - 118
      - 159
      - 114
      - 34
      d2:
      - 10
      - 48
      - 115
      - 154
      - 110
      - 32
      d3:
      - 10
      - 47
      - 111
      - 145
      - 100
      - 28
      d4:
      - 11
      - 53
      - 134
      - 188
      - 140
      - 43
      d5:
      - 11
      - 40
      - 48
      d6:
      - 10
      - 33
      - 36
  bbs-do:
    k_z: 2.6
    k_w: 3.1
    k_psi: 3.0
    k_r: 3.0
    k_p1:
    - 3.9
    - 4.0
    k_v1:
    - 1.4
    - 1.3
    k_r1:
    - 10.1
    - 9.6
    k_omega1:
    - 13.2
    - 14.2
    do_lambda:
    - 2.1
    - 2.0
    - 2.0
    - 2.5
    - 4.0
    - 3.0
  aflc:
    translation_poles_1_s:
    - -5.0
    - -5.0
    - -5.0
    - -5.0
    yaw_poles_1_s:
    - -5.0
    - -5.0
  aadrc:
    translation_poles_1_s:
    - -4.0
    - -4.0
    - -4.0
    - -4.0
    yaw_poles_1_s:
    - -5.0
    - -5.0
    eso_bandwidth_pos_rad_s: 50.0
    eso_bandwidth_yaw_rad_s: 25.0
    eso_alpha: 0.5
    eso_delta_pos_m: 0.1
    eso_delta_yaw_rad: 0.02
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
    sigma_m_s2:
    - 1.0
    - 1.0
    - 1.0
    varsigma_nm:
    - 0.1
    - 0.1
    - 0.1
    filter_omega_rad_s: 30.0
    filter_zeta: 0.9
  ppc:
    rho0_m:
    - 2.0
    - 2.0
    - 2.0
    rho_inf_m:
    - 0.6
    - 0.6
    - 0.6
    rho_decay_1_s: 0.3
    rho0_yaw_rad: 0.5
    rho_inf_yaw_rad: 0.15
    k_p_1_s:
    - 1.0
    - 1.0
    - 1.2
    k_v_1_s:
    - 2.0
    - 2.0
    - 3.0
    k_zeta_1_s:
    - 6.0
    - 6.0
    k_psi_1_s: 1.5
    k_omega_1_s:
    - 15.0
    - 15.0
    - 8.0
    rbf_nodes: 7
    rbf_span: 2.0
    rbf_width: 2.0
    rbf_gamma_v: 2.0
    rbf_sigma_v: 0.1
    rbf_gamma_omega: 0.5
    rbf_sigma_omega: 0.1
    do_lambda_v_1_s:
    - 2.0
    - 2.0
    - 2.0
    do_lambda_omega_1_s:
    - 2.0
    - 2.0
    - 2.0
    filter_omega_rad_s: 30.0
    max_tilt_rad: 0.5
    max_rate_rad_s: 2.0
sitl:
  servo_delay_s: 0.05  # SIM_Helicopter.cpp's servo buffer (50 ms), what --predict and identify's delay floor assume
  servo_lag_s: 0.015
  servo_rate_norm_s: 10.0
  gyro_noise_rad_s: 0.015
  att_noise_rad: 0.002
  pos_noise_m: 0.02
  pos_noise_gnss_m: 0.5
  pos_noise_tau_s: 2.0
  vel_noise_m_s: 0.02
  vel_noise_gnss_m_s: 0.1
  accel_noise_m_s2: 0.05
  latency_s: 0.03
  rate_kp_rp_1_s: 25.0
  rate_ki_rp_1_s2: 100.0
  rate_kp_yaw_1_s: 12.0
  rate_ki_yaw_1_s2: 30.0
  ang_p_rp_1_s: 4.5
  ang_p_yaw_1_s: 4.5
  pos_xy_p_1_s: 1.0
  vel_xy_p_1_s: 1.5
  vel_xy_i_1_s2: 0.5
  pos_z_p_1_s: 1.0
  vel_z_p_1_s: 3.0
  vel_z_i_1_s2: 1.5
  max_lean_rad: 0.35
  wind_n_m_s: 0.0
  wind_e_m_s: 0.0
  gust_std_m_s: 0.0
  gust_tau_s: 2.0
  drag_area_m2: 0.15
default_controller: bbs-gpio
