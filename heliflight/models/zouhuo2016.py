"""Seed 001 model (Zou & Huo 2016, Sec. 3.1, eqs. 8-16; numbers of Sec. 5) and its actuator map.

Frames: the paper's own, inertial z-up and body FLU (x forward, y left, z up along the shaft); the
SITL plant converts to NED/FRD in one place (``sitl.plants.zouhuo2016``). Rotor force and torque in
the body frame (paper Sec. 3.1, after eq. 14), with hub positions r_m = [-lm, 0, hm] (main rotor
hub above and lm behind the c.g.) and r_t = [-lt, 0, ht] (tail rotor behind and above):

    n   = [S_a, -S_b, C_a C_b]                        disc normal; a > 0 tilts it forward, b > 0 right
    f   = T_m n + [0, T_t, 0]                          T_t > 0 pushes the tail left (nose right)
    tau = r_m x (T_m n) + [L b, M a, 0] + tau_m n + r_t x [0, T_t, 0] + [0, tau_t, 0]
    tau_i = C_i |T_i|^1.5 + D_i                        anti-torques (main along n, tail along y)

which expands to the paper's rows
    tau_x = T_m hm S_b + L b + tau_m S_a - T_t ht
    tau_y = T_m lm C_a C_b + T_m hm S_a + M a + tau_t - tau_m S_b
    tau_z = T_m lm S_b - T_t lt + tau_m C_a C_b.
Sign reading: the extracted text lost its minus signs, and two of its printed terms (+T_t ht in
tau_x, -T_m lm S_b in tau_z) cannot both hold with the other rows for one geometry; we take every
term from r x F with the geometry above (verified by the sign tests). The law's simplified model
(16) uses the same signs: A_tau = [[-ht, tau_m, T_m hm + L], [0, T_m hm + M, -tau_m],
[-lt, 0, T_m lm]], tau_B = [0, T_m lm, tau_m].

Actuator map (not in the paper, every number an estimate documented in the profile): collective
sets main thrust around the hover trim, T_m = T_m0 + K_col col - K_w w_up (w_up: body-z velocity,
inflow/heave damping); cyclic sets the quasi-steady flapping a_ss = a0 - A_lon lon,
b_ss = b0 + B_lat lat, reached through the first-order tip-path-plane lag of Mettler (2003):
    a' = (a_ss - a)/tau_f - q_flu,   b' = (b_ss - b)/tau_f - p_flu;
pedal sets tail thrust T_t = T_t0 + K_ped ped. Positive lon pitches nose up, positive lat rolls
right, positive ped yaws nose right, positive col climbs (the seed-000 input signs).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np


@dataclass(frozen=True)
class ZouHuo2016Params:
    g_m_s2: float
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]  # Jx, Jy, Jz (paper frame; equal in FRD)
    inertia_xz_kg_m2: float  # J = [[Jx, 0, -Jxz], [0, Jy, 0], [-Jxz, 0, Jz]] in FLU
    hm_m: float
    lm_m: float
    ht_m: float
    lt_m: float
    stiffness_l_nm_rad: float
    stiffness_m_nm_rad: float
    c_m: float  # N m / N^1.5
    d_m_nm: float
    c_t: float
    d_t_nm: float
    col_thrust_n_rad: float
    heave_damping_n_s_m: float
    lon_flap_rad_rad: float
    lat_flap_rad_rad: float
    ped_thrust_n_rad: float
    flap_time_constant_s: float

    @classmethod
    def from_profile(cls, profile) -> "ZouHuo2016Params":
        if profile.model != "zouhuo2016":
            from heliflight.profile import ProfileError

            raise ProfileError(f"{profile.source_path}: model '{profile.model}' is not zouhuo2016")
        ph = profile.physics
        return cls(
            g_m_s2=ph.gravity_m_s2,
            mass_kg=ph.mass_kg,
            inertia_kg_m2=tuple(float(v) for v in ph.inertia_kg_m2),
            inertia_xz_kg_m2=ph.inertia_xz_kg_m2,
            hm_m=ph.hub_height_hm_m,
            lm_m=ph.hub_aft_lm_m,
            ht_m=ph.tail_height_ht_m,
            lt_m=ph.tail_arm_lt_m,
            stiffness_l_nm_rad=ph.rotor_stiffness_l_nm_rad,
            stiffness_m_nm_rad=ph.rotor_stiffness_m_nm_rad,
            c_m=ph.main_torque_c_nm_n1_5,
            d_m_nm=ph.main_torque_d_nm,
            c_t=ph.tail_torque_c_nm_n1_5,
            d_t_nm=ph.tail_torque_d_nm,
            col_thrust_n_rad=ph.col_thrust_n_rad,
            heave_damping_n_s_m=ph.heave_damping_n_s_m,
            lon_flap_rad_rad=ph.lon_flap_rad_rad,
            lat_flap_rad_rad=ph.lat_flap_rad_rad,
            ped_thrust_n_rad=ph.ped_thrust_n_rad,
            flap_time_constant_s=ph.flap_time_constant_s,
        )

    def perturbed(self, rng: np.random.Generator, fraction: float = 0.1) -> "ZouHuo2016Params":
        """Every parameter but g scaled by an independent factor U(1-f, 1+f)."""
        changes = {}
        for f in fields(self):
            if f.name == "g_m_s2":
                continue
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                changes[f.name] = tuple(x * (1.0 + rng.uniform(-fraction, fraction)) for x in v)
            else:
                changes[f.name] = v * (1.0 + rng.uniform(-fraction, fraction))
        return replace(self, **changes)

    def inertia_flu(self) -> np.ndarray:
        jx, jy, jz = self.inertia_kg_m2
        return np.array([[jx, 0.0, -self.inertia_xz_kg_m2], [0.0, jy, 0.0], [-self.inertia_xz_kg_m2, 0.0, jz]])


def anti_torque_nm(c: float, d: float, thrust_n: float) -> float:
    """tau_i = C_i |T_i|^1.5 + D_i (Sec. 3.1)."""
    return c * abs(thrust_n) ** 1.5 + d


def rotor_force_torque_flu(p: ZouHuo2016Params, tm_n: float, tt_n: float, a_rad: float, b_rad: float):
    """Full (not small-angle) body force f and torque tau of Sec. 3.1 in FLU, as lists."""
    sa, ca, sb, cb = math.sin(a_rad), math.cos(a_rad), math.sin(b_rad), math.cos(b_rad)
    tau_m = anti_torque_nm(p.c_m, p.d_m_nm, tm_n)
    tau_t = anti_torque_nm(p.c_t, p.d_t_nm, tt_n)
    hm, lm, ht, lt = p.hm_m, p.lm_m, p.ht_m, p.lt_m
    f = [tm_n * sa, -tm_n * sb + tt_n, tm_n * ca * cb]
    tau = [
        tm_n * hm * sb + p.stiffness_l_nm_rad * b_rad + tau_m * sa - tt_n * ht,
        tm_n * lm * ca * cb + tm_n * hm * sa + p.stiffness_m_nm_rad * a_rad + tau_t - tau_m * sb,
        tm_n * lm * sb - tt_n * lt + tau_m * ca * cb,
    ]
    return f, tau


def simplified_torque_model(p: ZouHuo2016Params, tm_n: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_tau, tau_B) of eq. (16): tau = A_tau [T_t, a, b] + tau_B + Delta_tau (FLU)."""
    tau_m = anti_torque_nm(p.c_m, p.d_m_nm, tm_n)
    a_tau = np.array(
        [
            [-p.ht_m, tau_m, tm_n * p.hm_m + p.stiffness_l_nm_rad],
            [0.0, tm_n * p.hm_m + p.stiffness_m_nm_rad, -tau_m],
            [-p.lt_m, 0.0, tm_n * p.lm_m],
        ]
    )
    return a_tau, np.array([0.0, tm_n * p.lm_m, tau_m])


@dataclass(frozen=True)
class HoverTrim:
    """Rotor inputs and attitude (NED ZYX) at which the helicopter hovers with zero rates."""

    thrust_n: float
    tail_thrust_n: float
    flap_a_rad: float
    flap_b_rad: float
    roll_rad: float
    pitch_rad: float


def hover_trim(p: ZouHuo2016Params) -> HoverTrim:
    """Solve force and torque balance (6 equations) for T_m, T_t, a, b, roll, pitch (yaw = 0)."""
    from scipy.optimize import fsolve

    from heliflight.frames import ned_from_zup, rotation_body_to_ned

    def residual(z):
        tm, tt, a, b, phi, th = z
        f, tau = rotor_force_torque_flu(p, tm, tt, a, b)
        acc_ned = rotation_body_to_ned(phi, th, 0.0) @ ned_from_zup(f) / p.mass_kg + [0.0, 0.0, p.g_m_s2]
        return [*acc_ned, *(np.asarray(tau) / (p.mass_kg * p.hm_m))]

    w = p.mass_kg * p.g_m_s2
    z0 = [w, anti_torque_nm(p.c_m, p.d_m_nm, w) / p.lt_m, 0.0, 0.0, 0.0, 0.0]
    z, _, ok, msg = fsolve(residual, z0, full_output=True, xtol=1e-13)
    if ok != 1 or np.max(np.abs(residual(z))) > 1e-9:
        raise ValueError(f"zouhuo2016: no hover trim found ({msg})")
    return HoverTrim(*(float(v) for v in z))


def rotor_inputs(p: ZouHuo2016Params, trim: HoverTrim, u_rad, w_up_body_m_s: float):
    """Actuator inputs u = [col, lon, lat, ped] (rad from trim) -> (T_m, T_t, a_ss, b_ss)."""
    col, lon, lat, ped = u_rad
    tm = trim.thrust_n + p.col_thrust_n_rad * col - p.heave_damping_n_s_m * w_up_body_m_s
    tt = trim.tail_thrust_n + p.ped_thrust_n_rad * ped
    return tm, tt, trim.flap_a_rad - p.lon_flap_rad_rad * lon, trim.flap_b_rad + p.lat_flap_rad_rad * lat


def actuator_inputs(p: ZouHuo2016Params, trim: HoverTrim, tm_n: float, tt_n: float, a_rad: float, b_rad: float,
                    w_up_body_m_s: float, omega_flu_rad_s) -> np.ndarray:
    """Inverse of ``rotor_inputs`` with the flapping lag inverted quasi-statically: the steady
    flapping at body rates (p, q) is a_ss - tau_f q, b_ss - tau_f p. (Inverting the lag dynamically,
    a_ss = a + tau_f (a' + q), amplified the command chatter in closed loop: not used.)"""
    tf = p.flap_time_constant_s
    a_ss = a_rad + tf * float(omega_flu_rad_s[1])
    b_ss = b_rad + tf * float(omega_flu_rad_s[0])
    return np.array(
        [
            (tm_n - trim.thrust_n + p.heave_damping_n_s_m * w_up_body_m_s) / p.col_thrust_n_rad,
            (trim.flap_a_rad - a_ss) / p.lon_flap_rad_rad,
            (b_ss - trim.flap_b_rad) / p.lat_flap_rad_rad,
            (tt_n - trim.tail_thrust_n) / p.ped_thrust_n_rad,
        ]
    )


def seed000_linearisation(p: ZouHuo2016Params, h: float = 1e-6) -> dict:
    """Hover linearisation in the seed-000 form (eq. 7) by central differences of this model.

    Flapping at its quasi-steady value (lag eliminated), FRD body rates, U = [col, lon, lat, ped].
    Returns m, J (diagonal: Jxz dropped), Zw, Zcol, A (3x3), B (3x4), and B_dropped: the pedal
    column's roll/pitch entries, which the seed-000 form requires to be zero.
    """
    trim = hover_trim(p)
    j_frd = np.diag([1.0, -1.0, -1.0]) @ p.inertia_flu() @ np.diag([1.0, -1.0, -1.0])
    j_inv = np.linalg.inv(j_frd)
    flip = np.array([1.0, -1.0, -1.0])

    def omega_dot_frd(om_frd, u):
        om_flu = flip * om_frd
        tm, tt, a_ss, b_ss = rotor_inputs(p, trim, u, 0.0)
        a = a_ss - p.flap_time_constant_s * om_flu[1]
        b = b_ss - p.flap_time_constant_s * om_flu[0]
        _, tau = rotor_force_torque_flu(p, tm, tt, a, b)
        return j_inv @ (flip * np.asarray(tau))

    om0, u0 = np.zeros(3), np.zeros(4)
    a_mat = np.zeros((3, 3))
    b_mat = np.zeros((3, 4))
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        a_mat[:, k] = (omega_dot_frd(om0 + d, u0) - omega_dot_frd(om0 - d, u0)) / (2 * h)
    for k in range(4):
        d = np.zeros(4)
        d[k] = h
        b_mat[:, k] = (omega_dot_frd(om0, u0 + d) - omega_dot_frd(om0, u0 - d)) / (2 * h)
    dropped = b_mat[0:2, 3].copy()
    b_mat[0:2, 3] = 0.0
    return {
        "mass_kg": p.mass_kg,
        "inertia_kg_m2": list(p.inertia_kg_m2),
        "z_w_1_s": -p.heave_damping_n_s_m / p.mass_kg,
        "z_col_m_rad_s2": -p.col_thrust_n_rad / p.mass_kg,
        "a_matrix_1_s": a_mat,
        "b_matrix_1_s2": b_mat,
        "b_dropped_1_s2": dropped,
    }
