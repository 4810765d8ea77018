# Align T-REX 250 (electric 250-class, flybarless/flybar head, 120-deg CCPM) of seed 003
# ("prescribed performance-based adaptive neural network control ... small-scale unmanned helicopter",
# Trex-250; its parameter table, taken from Chen et al., did not survive extraction).
#
# Published specifications used (Align T-REX 250 instruction manual / product page, as recalled:
# verify against the manual of your kit version): main rotor diameter ~460 mm (205 mm blades),
# tail rotor diameter ~108 mm, length ~418 mm, flying weight ~340-365 g depending on version.
# Everything else is ESTIMATED, derived as documented next to each value:
#   rotor:  R = 0.23 m, chord c = 0.025 m [estimate, blade planform], 2 blades -> solidity
#           sigma = 2c/(pi R) = 0.069; lift slope a = 5.7 /rad [estimate, low-Re section];
#           headspeed 3500 rpm [estimate, typical 250-class sport setting] -> Omega R = 84.3 m/s;
#           air density 1.225 kg/m^3; hover C_T = m g / (rho pi R^2 (Omega R)^2) = 0.00237,
#           lambda_i = sqrt(C_T / 2) = 0.0345.
#   heave:  hover derivatives of blade-element/momentum theory (Padfield, Helicopter Flight
#           Dynamics, 2nd ed., Sec. 4.2):
#           Z_w    = -2 a sigma A rho (Omega R) lambda_i / ((16 lambda_i + a sigma) m)        = -1.41 1/s
#           Z_col  = -(8/3) a sigma A rho (Omega R)^2 lambda_i / ((16 lambda_i + a sigma) m) = -158 m/s^2/rad
#           (Froude scaling of the X-Cell's identified Z_w gives -1.39 1/s: consistent.)
#   rates:  A and B of seed 000's X-Cell-60 model (hardware_profiles/xcell60_wang2019.yaml) carried
#           over by Froude scaling (Mettler, Dever, Feron, "Scaling effects and dynamic
#           characteristics of miniature rotorcraft", J. Guidance Control Dyn. 27(3), 2004):
#           length ratio lambda = 0.46 m / 1.53 m (X-Cell 60 rotor diameter, estimate) = 0.301;
#           frequencies (A, 1/s) scale by lambda^-1/2 = 1.824, angular accelerations per rad
#           input (B, 1/s^2) by lambda^-1 = 3.326. [estimate]
#   inertia: X-Cell inertia scaled by mass ratio and length ratio squared,
#           J = J_xcell (m / 8.2 kg) lambda^2. [estimate]
schema_version: 1
name: trex250_ppc
description: Align T-REX 250, seed-000 linear thrust/flapping model with T-REX-scaled parameters (seed 003)
model: wang2019

physics:
  gravity_m_s2: 9.81
  mass_kg: 0.35                                   # Align spec flying weight ~340-365 g, rounded
  inertia_kg_m2: [6.9e-4, 1.31e-3, 1.08e-3]       # estimate: X-Cell J (m/8.2) lambda^2, see header
  z_w_1_s: -1.41                                  # estimate: BEMT hover heave damping, see header
  z_col_m_rad_s2: -158.0                          # estimate: BEMT collective derivative, see header
  a_matrix_1_s:                                   # estimate: X-Cell A x 1.824 (Froude), see header
    - [-87.86, 0.0, 0.0]
    - [0.0, -46.51, 0.0]
    - [0.0, 0.0, -1.79]
  b_matrix_1_s2:                                  # estimate: X-Cell B x 3.326 (Froude), see header
    - [0.0, 0.0, 5619.0, 0.0]
    - [0.0, 2975.0, 0.0, 0.0]
    - [-1.23, 0.0, 0.0, 451.7]

# Deviations from hover trim [dcol, dlon, dlat, dped]: collective -5..+12 deg about ~5 deg hover
# trim, cyclic +-8 deg, tail +-20 deg (typical 250-class setup; estimate).
limits:
  input_min_rad: [-0.17, -0.14, -0.14, -0.35]
  input_max_rad: [0.12, 0.14, 0.14, 0.35]

envelope:
  max_tilt_rad: 0.6
  max_rate_rad_s: 6.0
  max_speed_m_s: 5.0
  geofence_north_m: [-20.0, 20.0]
  geofence_east_m: [-20.0, 20.0]
  altitude_m: [-1.0, 15.0]

actuators:
  swashplate: H3-120                              # Align 120-deg CCPM
  collective_deg: {min: -5.0, max: 12.0, trim: 5.0}
  cyclic_max_deg: 8.0
  tail_deg: {min: -20.0, max: 20.0, trim: 4.0}
  servo_pwm_us: {min: 1000, max: 2000, trim: 1520}
  channels: {swash1: 1, swash2: 2, swash3: 3, tail: 4}
  reversed: {swash1: false, swash2: false, swash3: false, tail: false}

controllers:
  # Seed 003 law (heliflight/control/ppc.py, reconstructed); gains tuned here on trex-figure8 offline
  # and through the bridge against the SITL (20 ms latency, servo lag): k_omega 30 for the same
  # reason as bbs below (15-20 oscillates with latency, 25-40 flies; bbs needs 40 with sensor noise).
  ppc:
    rho0_m: [1.0, 1.0, 1.0]           # rho_i(0), must exceed the initial error
    rho_inf_m: [0.25, 0.25, 0.25]     # steady-state bound
    rho_decay_1_s: 0.3                # l
    rho0_yaw_rad: 0.5
    rho_inf_yaw_rad: 0.15
    k_p_1_s: [1.0, 1.0, 1.2]
    k_v_1_s: [2.0, 2.0, 3.0]
    k_zeta_1_s: [6.0, 6.0]
    k_psi_1_s: 1.5
    k_omega_1_s: [30.0, 30.0, 8.0]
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
    max_rate_rad_s: 3.0
    c_zeta_g: 10.0                    # Lyapunov weight of d_zeta (x g): 1 (default) oscillates in rates output through the bridge
  # Seed 000 laws: the X-Cell gains of Wang et al. Sec. 4 (the law inverts this profile's own model),
  # except k_omega1 = 40 (paper 13-14): the T-REX's rate loop must be well faster than its attitude
  # loop once MAVLink latency (20 ms) and servo lag act; at 13-14 both laws oscillate in pitch at
  # ~10 rad/s and trip the tilt envelope through the bridge (measured against the SITL, wall clock).
  bbs-gpio:
    k_z: 2.5
    k_w: 3.0
    k_psi: 2.0
    k_r: 2.0
    k_p1: [3.8, 3.9]
    k_v1: [1.3, 1.2]
    k_r1: [10.0, 9.5]
    k_omega1: [40.0, 40.0]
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
    k_omega1: [40.0, 40.0]
    do_lambda: [2.1, 2.0, 2.0, 2.5, 4.0, 3.0]
  # seed-002 laws (Martini et al. 2010, Sec. 5 settings), as on the X-Cell, through this profile's own
  # linear model. Measured on trex-figure8 (seed 0): RMS 3-D error AFLC 29 mm, AADRC 4 mm.
  aflc:
    translation_poles_1_s: [-10.0, -10.0, -10.0, -10.0]
    yaw_poles_1_s: [-5.0, -5.0]
  aadrc:
    translation_poles_1_s: [-10.0, -10.0, -10.0, -10.0]
    yaw_poles_1_s: [-5.0, -5.0]
    eso_bandwidth_pos_rad_s: 50.0
    eso_bandwidth_yaw_rad_s: 25.0
    eso_alpha: 0.5
    eso_delta_pos_m: 0.1
    eso_delta_yaw_rad: 0.02
  # Zou & Huo 2016 (seed 001) Sec. 5 gains except the torque-valued ones, scaled by the inertia ratio
  # J_trex / J_xcell = 0.0039 so the loops keep the X-Cell's bandwidths: c_omega 15 -> 0.06 N m s/rad,
  # varsigma 0.1 -> 4e-4 N m. Measured on trex-figure8: RMS 86 mm; its roll-rate peak at the reference's
  # velocity step at 7 s is 7.4 rad/s, above the 6 rad/s envelope (c_omega 0.03/0.015 do not help).
  zouhuo:
    c_p: 0.5
    c_v: 0.5
    c_r: 4.0
    b_r: 0.2
    c_psi: 1.0
    c_omega: 0.06
    k_eta: 4.0
    l_eta: 1.0
    alpha_eta: 4.0
    beta_eta: 4.0
    epsilon: 0.1
    sigma_m_s2: [1.0, 1.0, 1.0]
    varsigma_nm: [4.0e-4, 4.0e-4, 4.0e-4]
    filter_omega_rad_s: 30.0
    filter_zeta: 0.9
