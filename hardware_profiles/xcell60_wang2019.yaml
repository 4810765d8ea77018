# X-Cell-60-class helicopter of seed 000: Wang, Yu, Li, Liu, "Composite block backstepping trajectory
# tracking control for disturbed unmanned helicopters", Aerosp. Sci. Technol. (2019), Sec. 4
# (model numbers from Fang et al., Nonlinear Dyn. 83 (2016)). A/B decoded as in ../shared/REFERENCE.md:
# 1689.5/48.1757 = 894.5/25.5048 = 35.07 (Blat/tau_m = Alon/tau_m) fixes the entry placement.
schema_version: 1
name: xcell60_wang2019
description: X-Cell-60-class airframe, linear thrust/flapping model of Wang et al. 2019 eq. (7)
model: wang2019

physics:
  gravity_m_s2: 9.81                 # Sec. 4
  mass_kg: 8.2                       # Sec. 4
  inertia_kg_m2: [0.18, 0.34, 0.28]  # Jxx, Jyy, Jzz, Sec. 4
  z_w_1_s: -0.7615                   # Zw, Sec. 4
  z_col_m_rad_s2: -131.4125          # Zcol, Sec. 4
  # A = [[-tau_m Lb, -tau_m La, 0], [-tau_m Mb, -tau_m Ma, 0], [0, 0, Nr]] (eq. 6), Sec. 4 values
  a_matrix_1_s:
    - [-48.1757, 0.0, 0.0]
    - [0.0, -25.5048, 0.0]
    - [0.0, 0.0, -0.9808]
  # B = [[0, Llon, Llat, 0], [0, Mlon, Mlat, 0], [Ncol, 0, 0, Nped]] (eq. 6), Sec. 4 values;
  # columns are U = [dcol, dlon, dlat, dped]: roll is driven by dlat, pitch by dlon.
  b_matrix_1_s2:
    - [0.0, 0.0, 1689.5, 0.0]
    - [0.0, 894.5, 0.0, 0.0]
    - [-0.3705, 0.0, 0.0, 135.8]

# Input deviations from hover trim [dcol, dlon, dlat, dped]. The paper gives no limits; these are
# typical X-Cell-60 travel about trim (collective -3..+12 deg around ~5 deg trim, cyclic +-8 deg,
# tail +-20 deg) rounded: an estimate, not from the paper.
limits:
  input_min_rad: [-0.14, -0.14, -0.14, -0.35]
  input_max_rad: [0.12, 0.14, 0.14, 0.35]

envelope:
  max_tilt_rad: 0.6
  max_rate_rad_s: 3.0
  max_speed_m_s: 8.0
  geofence_north_m: [-60.0, 60.0]
  geofence_east_m: [-60.0, 60.0]
  altitude_m: [-1.0, 40.0]            # height above home (up positive)

actuators:
  swashplate: H3-120
  collective_deg: {min: -3.0, max: 12.0, trim: 5.0}
  cyclic_max_deg: 8.0
  tail_deg: {min: -20.0, max: 20.0, trim: 4.0}
  servo_pwm_us: {min: 1000, max: 2000, trim: 1500}
  channels: {swash1: 1, swash2: 2, swash3: 3, tail: 4}
  reversed: {swash1: false, swash2: false, swash3: false, tail: false}

controllers:
  # Sec. 4: gains of the proposed BBS+GPIO law (22), (27), (36) and GPIO (12)/(14) gains.
  bbs-gpio:
    k_z: 2.5
    k_w: 3.0
    k_psi: 2.0
    k_r: 2.0
    k_p1: [3.8, 3.9]
    k_v1: [1.3, 1.2]
    k_r1: [10.0, 9.5]
    k_omega1: [13.0, 14.0]
    gpio_gains:                       # beta_i,1..beta_i,n; order n = list length (6,6,6,6,3,3)
      d1: [10, 49, 118, 159, 114, 34]
      d2: [10, 48, 115, 154, 110, 32]
      d3: [10, 47, 111, 145, 100, 28]
      d4: [11, 53, 134, 188, 140, 43]
      d5: [11, 40, 48]
      d6: [10, 33, 36]
  # Sec. 4: gains of the BBS+DOs baseline with the first-order nonlinear DOs (46)/(48).
  bbs-do:
    k_z: 2.6
    k_w: 3.1
    k_psi: 3.0
    k_r: 3.0
    k_p1: [3.9, 4.0]
    k_v1: [1.4, 1.3]
    k_r1: [10.1, 9.6]
    k_omega1: [13.2, 14.2]
    do_lambda: [2.1, 2.0, 2.0, 2.5, 4.0, 3.0]   # lambda_1..6 for d1..d6
  # seed-002 laws (Martini et al. 2010) flying this airframe through its linear model. Yaw poles and
  # ESO settings are the paper's (Sec. 5, for the VARIO); the translation poles are retuned for the
  # X-Cell with servo dynamics: at the paper's 4 x -10 1/s the figure eight's velocity jump at 7 s
  # tilts the X-Cell past 0.6 rad (aflc) / rolls it past 3 rad/s (aadrc) behind the SITL's 5 ms
  # delay + 15 ms servo lag. 4 x -5 (aflc) and 4 x -4 1/s (aadrc: its ESO adds phase lag; at -5 it
  # trips in rates output) fly both laws in actuator and rates output, max tilt ~0.37 rad
  # (tests/test_bridge_all_laws.py). The paper's -10 still flies offline (tests/test_vario_cross.py).
  # rate_loop_tau_s: default [0.04, 0.04, 0.08] s, ~1 / the SITL's rate P (25, 12 1/s).
  aflc:
    translation_poles_1_s: [-5.0, -5.0, -5.0, -5.0]
    yaw_poles_1_s: [-5.0, -5.0]
  aadrc:
    translation_poles_1_s: [-4.0, -4.0, -4.0, -4.0]
    yaw_poles_1_s: [-5.0, -5.0]
    eso_bandwidth_pos_rad_s: 50.0
    eso_bandwidth_yaw_rad_s: 25.0
    eso_alpha: 0.5
    eso_delta_pos_m: 0.1
    eso_delta_yaw_rad: 0.02
  # Zou & Huo 2016 (seed 001) Sec. 5 gains, unchanged; model knowledge from this profile's physics
  # (m, J) and allocation through eq. (7) (heliflight.control.allocation); filter: estimate.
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
  # Seed 003 law (heliflight/control/ppc.py, reconstructed), tuned here on the wang2019 scenario.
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

# Built-in SITL (heliflight sitl): servo, estimator and baseline-autopilot settings. Free mapping of
# numbers; every key is optional (defaults in sitl/*.py) and unknown keys are rejected.
sitl:
  servo_delay_s: 0.005          # PWM frame + servo electronics transport delay
  servo_lag_s: 0.015            # first-order servo time constant (digital heli cyclic servo class)
  servo_rate_norm_s: 10.0       # slew limit: full travel -1..1 in 0.2 s (~0.1 s/60 deg servo)
  gyro_noise_rad_s: 0.015       # ArduPilot EK3_GYRO_P_NSE default
  att_noise_rad: 0.002          # EKF attitude output noise (~0.1 deg)
  pos_noise_m: 0.02             # RTK-class EKF position error (Gauss-Markov std), --noise default
  pos_noise_gnss_m: 0.5         # plain GNSS position error, --noise gnss
  pos_noise_tau_s: 2.0          # correlation time of the position error
  vel_noise_m_s: 0.02           # RTK-class velocity noise
  vel_noise_gnss_m_s: 0.1       # plain GNSS velocity noise
  accel_noise_m_s2: 0.05        # HIGHRES_IMU accelerometer noise
  latency_s: 0.03               # estimate -> offboard computer latency (real links: 0.01-0.11 s)
  rate_kp_rp_1_s: 25.0          # baseline rate loop P (roll/pitch), on top of model feed-forward
  rate_ki_rp_1_s2: 100.0        # baseline rate loop I (roll/pitch)
  rate_kp_yaw_1_s: 12.0         # baseline yaw rate P
  rate_ki_yaw_1_s2: 30.0        # baseline yaw rate I
  ang_p_rp_1_s: 4.5             # ArduPilot ATC_ANG_RLL_P/ATC_ANG_PIT_P default
  ang_p_yaw_1_s: 4.5            # ArduPilot ATC_ANG_YAW_P default
  pos_xy_p_1_s: 1.0             # ArduPilot PSC_POSXY_P default
  vel_xy_p_1_s: 1.5             # PSC_VELXY_P, heli-typical (below the multicopter 2.0)
  vel_xy_i_1_s2: 0.5            # PSC_VELXY_I
  pos_z_p_1_s: 1.0              # PSC_POSZ_P default
  vel_z_p_1_s: 3.0              # vertical velocity P
  vel_z_i_1_s2: 1.5             # vertical velocity I
  max_lean_rad: 0.35            # lean limit of the baseline position controller (~20 deg)
  wind_n_m_s: 0.0               # steady wind towards north (m/s)
  wind_e_m_s: 0.0               # steady wind towards east (m/s)
  gust_std_m_s: 0.0             # gust standard deviation (Gauss-Markov)
  gust_tau_s: 2.0               # gust correlation time
  drag_area_m2: 0.15            # Cd*A of the fuselage for wind forces (estimate)
