# Raptor-90-class helicopter of seed 001: Zou, Huo, "Singularity-free backstepping controller for model
# helicopters", ISA Transactions (2016), Sec. 5 (physical numbers cited there from its ref. [16]).
# Frames: the paper's (inertial z-up, body FLU); the plant converts to NED/FRD (sitl/plants/zouhuo2016.py).
# Model equations and sign reading: heliflight/models/zouhuo2016.py.
schema_version: 1
name: raptor90_zouhuo2016
description: Raptor-90-class airframe, rigid body with main/tail rotor thrust and flapping (Zou & Huo 2016)
model: zouhuo2016

physics:
  gravity_m_s2: 9.81                  # Sec. 5 (g not printed; standard value)
  mass_kg: 7.4                        # m, Sec. 5
  inertia_kg_m2: [0.16, 0.30, 0.32]   # Jx, Jy, Jz, Sec. 5
  inertia_xz_kg_m2: 0.05              # Jxz, Sec. 5; J = [[Jx,0,-Jxz],[0,Jy,0],[-Jxz,0,Jz]] (Sec. 3.1)
  hub_height_hm_m: 0.25               # hm, Sec. 5: main hub above the c.g.
  hub_aft_lm_m: 0.01                  # lm, Sec. 5: main hub behind the c.g.
  tail_height_ht_m: 0.12              # ht, Sec. 5: tail rotor hub above the c.g.
  tail_arm_lt_m: 0.9                  # lt, Sec. 5: tail rotor hub behind the c.g.
  rotor_stiffness_l_nm_rad: 25.23     # L, Sec. 5
  rotor_stiffness_m_nm_rad: 25.23     # M, Sec. 5
  main_torque_c_nm_n1_5: 0.00452      # Cm, Sec. 5 (tau_m = Cm |Tm|^1.5 + Dm)
  main_torque_d_nm: 0.08488           # Dm, Sec. 5
  tail_torque_c_nm_n1_5: 0.005066     # Ct, Sec. 5
  tail_torque_d_nm: 0.008488          # Dt, Sec. 5
  # Actuator map: the paper's inputs are thrusts and flapping angles; these numbers are ESTIMATES.
  # ESTIMATE: dTm/dcol from blade-element/momentum theory for a 1.56 m rotor (R = 0.78 m, chord
  # 0.06 m, 2 blades, Omega = 170 rad/s, lift slope 5.7): (rho a sigma A (Omega R)^2 / 6) x inflow
  # factor 0.63 = 1.2e3 N/rad, rounded down; Zcol = -135 m/s^2/rad, close to seed 000's -131.
  col_thrust_n_rad: 1000.0
  # ESTIMATE: heave (inflow) damping, seed 000's X-Cell Zw = -0.76 1/s scaled by mass (7.4 kg).
  heave_damping_n_s_m: 5.6
  # ESTIMATE: tip-path-plane tilt per rad of cyclic blade pitch, 1:1 (hingeless rotor in hover).
  lon_flap_rad_rad: 1.0
  lat_flap_rad_rad: 1.0
  # ESTIMATE: tail thrust per rad of pedal, chosen so that Nped = 123 1/s^2 ~ seed 000's 135.8.
  ped_thrust_n_rad: 40.0
  # ESTIMATE: tip-path-plane time constant 16/(gamma Omega) of the paper's flybarless (hinge spring
  # L, M) rotor: Lock number gamma = rho a c R^4 / I_b = 4.1 for 0.71 m, 0.17 kg blades (I_b = 0.038
  # kg m^2), Omega = 168 rad/s (1600 rpm) -> 0.023 s, rounded up. (Mettler 2003 identified 0.046 s
  # on the flybarred X-Cell 60.)
  flap_time_constant_s: 0.025

# Hover linearisation of this plant in the seed-000 form (eq. 7), computed numerically by
# heliflight.models.zouhuo2016.seed000_linearisation (central differences, quasi-steady flapping,
# FRD rates) and checked against it in tests/test_zouhuo_plant.py. Two simplifications of that form:
# J is diagonal (Jxz = 0.05 dropped) and the pedal column's roll/pitch entries (-68.50, -1.81 1/s^2,
# from tail height ht and the Jxz coupling) are set to 0 as the BBS law requires; laws using this
# model see them as disturbances. It lets laws built on seed 000's model (BBS) fly this airframe.
linear_model:
  gravity_m_s2: 9.81
  mass_kg: 7.4
  inertia_kg_m2: [0.16, 0.30, 0.32]
  z_w_1_s: -0.75676
  z_col_m_rad_s2: -135.135
  a_matrix_1_s:
    - [-7.14198, 0.47401, 0.0]
    - [-0.24045, -3.61487, 0.0]
    - [1.17037, -0.07787, 0.0]
  b_matrix_1_s2:
    - [69.3762, -18.9604, 285.679, 0.0]
    - [-17.2956, 144.595, 9.61813, 0.0]
    - [-191.591, 3.11483, -46.8147, 123.203]

# Input deviations from hover trim [dcol, dlon, dlat, dped]. ESTIMATE (the paper gives none):
# collective +-0.08 rad = +-80 N about the 72.6 N hover thrust, cyclic +-0.14 rad (8 deg) of flapping,
# pedal +-0.35 rad = +-14 N tail thrust.
limits:
  input_min_rad: [-0.08, -0.14, -0.14, -0.35]
  input_max_rad: [0.08, 0.14, 0.14, 0.35]

envelope:
  max_tilt_rad: 0.7
  max_rate_rad_s: 3.0
  max_speed_m_s: 8.0
  geofence_north_m: [-60.0, 60.0]
  geofence_east_m: [-60.0, 60.0]
  altitude_m: [-1.0, 40.0]            # height above home (up positive)

# ESTIMATE: typical 90-size CCPM setup (120 deg swash, pitch -4..+11 deg, hover ~5.5 deg).
actuators:
  swashplate: H3-120
  collective_deg: {min: -4.0, max: 11.0, trim: 5.5}
  cyclic_max_deg: 8.0
  tail_deg: {min: -20.0, max: 20.0, trim: 5.0}
  servo_pwm_us: {min: 1000, max: 2000, trim: 1500}
  channels: {swash1: 1, swash2: 2, swash3: 3, tail: 4}
  reversed: {swash1: false, swash2: false, swash3: false, tail: false}

controllers:
  # Sec. 5.1: gains of the singularity-free backstepping law (26), (28), (35), (39), (43);
  # sigma, varsigma: bounds of the unmodelled dynamics (19). The command filter of Remark 2
  # (Farrell et al. 2009) has no published numbers: ESTIMATE, 30 rad/s, damping 0.9.
  # ONE CHANGE from the paper: c_omega = 5 (paper: 15). c_omega is a torque gain, so 15 gives a
  # roll-rate loop of c_omega/Jx = 94 rad/s, which the 0.025 s flapping lag of this plant (absent in
  # the paper's model) and a 50 Hz loop cannot follow: bounded, but the cyclic limit-cycles between
  # its +-0.14 rad stops (~9 Hz, saturated ~60 % of the time). With 5 (31 rad/s) the flight is clean
  # and the tracking the same; tests/test_zouhuo_law.py flies both.
  zouhuo:
    c_p: 0.5
    c_v: 0.5
    c_r: 4.0
    b_r: 0.2
    c_psi: 1.0
    c_omega: 5.0
    k_eta: 4.0
    l_eta: 1.0
    alpha_eta: 4.0
    beta_eta: 4.0
    epsilon: 0.1
    sigma_m_s2: [1.0, 1.0, 1.0]
    varsigma_nm: [0.1, 0.1, 0.1]
    filter_omega_rad_s: 30.0
    filter_zeta: 0.9
  # Seed 000's Sec. 4 gains (X-Cell 60), checked to fly this airframe (tests/test_zouhuo_cross.py).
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
