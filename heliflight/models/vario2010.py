"""VARIO Benzin Trainer model of seed 002 (Martini, Leonard, Abba 2010, Sec. 2; Vilchis 2001).

The same module gives the SITL plant its (perturbed) truth and the AFLC/AADRC laws their nominal
model. Frame: NED inertial, FRD body (``heliflight.frames``); the paper's frame is converted here
and nowhere else: its forces of Table 1 are written directly in FRD (thrust TM along body z,
negative = up, as the paper's TM = -77.2 N at hover).

Main rotor (blade-element/momentum theory, Prouty 1995 ch. 1, the source of eqs. 5-7):
    T  = k_t W^2 th0 - k_v W v_t,        v_t = v_i - w_b (through-flow, w_b body-z speed)
    CM = k_q W^2 + T v_t / W             (profile + induced drag torque)
    v_i = v_h + v_raf                    (eq. 7 reading: vertical gust adds to the induced velocity)
    D_vi = k_d v_i |v_i|                 (fuselage drag of the rotor downwash, Table 1 fzc = TM + D_vi)
with k_t = rho a b c R^3 / 6 and k_v = rho a b c R^2 / 4. W is the rotor speed (paper: gamma-dot).
The gust thus changes TM by -k_v W v_raf, CM by (k_t W th0 - 2 k_v v_i) v_raf + ... and D_vi: the
structure (gamma-dot v_raf, gamma-dot v_raf u1, v_raf^2, v_h v_raf terms) of the garbled eq. (7).

Rotor speed (the 7th DOF): the engine torque Cmot = k_mot u1 (paper, after Table 1; u1 = th0, the
main collective, which also sets engine power, as an RC throttle curve) drives the rotor; the
fuselage gets the reaction -Cmot. With S = r + W the rotor's absolute spin:
    I_r S' = Cmot - CM.
Neglected (named): the rotor's gyroscopic moment on the fuselage (a hinged/teetering rotor carries it
by flapping) and tail-rotor torque/height.

Flapping (Table 1 with a1s = u3, b1s = u4) plus the quasi-steady rate lag of the rotor (Mettler 2003,
tau_f = 16 / (Lock number W)): a1s = u3 - tau_f q, b1s = u4 - tau_f p. Forces/moments (FRD):
    Fx = TM a1s - drag,  Fy = -TM b1s + TT - drag,  Fz = TM + D_vi - drag
    L = (k_b + T zM) b1s,  M = (k_a + T zM) a1s,  N = -xT TT - Cmot
    TT = k_tt W^2 u2 - k_tv W (v_b - xT r)     (tail rotor geared to the main rotor)
Inputs: u1 = th0 [rad] main collective, u2 [rad] tail collective, u3 [rad] longitudinal and u4 [rad]
lateral cyclic (the paper gives u1, u2 as swashplate displacements in m; we use the blade pitch they
set, so every input is an angle). Plant protocol mapping: u = [col, lon, lat, ped] from trim =
[u1 - u1*, u3 - u3*, u4 - u4*, u2* - u2]; positive lon pitches nose-up, positive lat rolls right,
positive ped yaws right (the tail thrust TT < 0 points left at hover; ped reduces it), as seed 000.

Coefficients that the paper fixes (hover: W = 130 rad/s, TM = -77.2 N, CM = 3.66 N m; m = 7.5 kg,
Vilchis) determine th0*, k_q, k_mot and k_d; see ``derive``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class Vario2010Params:
    g_m_s2: float
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    rotor_inertia_kg_m2: float
    hub_stiffness_nm_rad: tuple[float, float]  # k_a (pitch), k_b (roll)
    hub_height_m: float  # zM, hub above CG
    flap_rate_lag_s: float
    tail_arm_m: float  # xT, tail rotor behind CG
    tail_thrust_n_s2_rad: float  # k_tt
    tail_inflow_n_s_m: float  # k_tv
    fuselage_drag_kg_m: tuple[float, float, float]
    # main rotor, derived from the physics section by ``derive``
    k_thrust: float  # k_t, N s^2 / rad
    k_inflow: float  # k_v, N s / m
    k_profile: float  # k_q, N m s^2
    k_mot_nm_rad: float  # k_mot
    k_downwash_kg_m: float  # k_d
    v_hover_m_s: float  # v_h

    @classmethod
    def from_physics(cls, ph) -> "Vario2010Params":
        return derive(ph)

    @classmethod
    def from_profile(cls, profile) -> "Vario2010Params":
        if profile.model != "vario2010":
            raise ValueError(f"profile '{profile.name}' has model '{profile.model}', not vario2010")
        return derive(profile.physics)

    def perturbed(self, rng: np.random.Generator, fraction: float = 0.1) -> "Vario2010Params":
        """Every parameter but g scaled by an independent factor U(1-f, 1+f)."""
        out = {}
        for f in fields(self):
            if f.name == "g_m_s2":
                continue
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                out[f.name] = tuple(x * (1.0 + rng.uniform(-fraction, fraction)) for x in v)
            else:
                out[f.name] = v * (1.0 + rng.uniform(-fraction, fraction))
        return replace(self, **out)


def derive(ph) -> Vario2010Params:
    """Main-rotor coefficients from blade geometry and the paper's hover numbers (Sec. 2, 5)."""
    rho, r = ph.air_density_kg_m3, ph.rotor_radius_m
    abc = rho * ph.blade_lift_slope_1_rad * ph.blade_count * ph.blade_chord_m
    k_t = abc * r**3 / 6.0
    k_v = abc * r**2 / 4.0
    w, t_h, cm_h = ph.hover_rotor_speed_rad_s, ph.hover_thrust_n, ph.hover_rotor_torque_nm
    v_h = math.sqrt(t_h / (2.0 * rho * math.pi * r * r))  # eq. (5), momentum theory
    th0 = (t_h + k_v * w * v_h) / (k_t * w * w)
    k_q = (cm_h - t_h * v_h / w) / (w * w)
    weight = ph.mass_kg * ph.gravity_m_s2
    if k_q <= 0.0:
        raise ValueError("hover rotor torque is below the ideal induced torque T v_h / W: inconsistent physics")
    if t_h <= weight:
        raise ValueError("hover thrust must exceed the weight (the difference is the downwash drag D_vi)")
    return Vario2010Params(
        g_m_s2=ph.gravity_m_s2,
        mass_kg=ph.mass_kg,
        inertia_kg_m2=tuple(float(v) for v in ph.inertia_kg_m2),
        rotor_inertia_kg_m2=ph.rotor_inertia_kg_m2,
        hub_stiffness_nm_rad=tuple(float(v) for v in ph.hub_stiffness_nm_rad),
        hub_height_m=ph.hub_height_m,
        flap_rate_lag_s=ph.flap_rate_lag_s,
        tail_arm_m=ph.tail_arm_m,
        tail_thrust_n_s2_rad=ph.tail_thrust_n_s2_rad,
        tail_inflow_n_s_m=ph.tail_inflow_n_s_m,
        fuselage_drag_kg_m=tuple(float(v) for v in ph.fuselage_drag_kg_m),
        k_thrust=k_t,
        k_inflow=k_v,
        k_profile=k_q,
        k_mot_nm_rad=cm_h / th0,  # Cmot = CM at the hover collective
        k_downwash_kg_m=(t_h - weight) / (v_h * v_h),  # TM + D_vi = -m g at hover (Table 1, fzc)
        v_hover_m_s=v_h,
    )


# --- rotor and body forces: shared by the plant (truth) and the laws (nominal inversion) --------


def main_rotor(p: Vario2010Params, w_rad_s: float, th0_rad: float, w_body_m_s: float, v_raf_m_s: float = 0.0):
    """(T [N, >0 up along -z_b], CM [N m], D_vi [N]) of the main rotor."""
    v_i = p.v_hover_m_s + v_raf_m_s
    v_t = v_i - w_body_m_s
    t = p.k_thrust * w_rad_s * w_rad_s * th0_rad - p.k_inflow * w_rad_s * v_t
    cm = p.k_profile * w_rad_s * w_rad_s + t * v_t / max(w_rad_s, 1.0)
    return t, cm, p.k_downwash_kg_m * v_i * abs(v_i)


def tail_thrust(p: Vario2010Params, w_rad_s: float, u2_rad: float, v_body_m_s: float, r_rad_s: float) -> float:
    """TT [N] along +y_b."""
    w = w_rad_s
    return p.tail_thrust_n_s2_rad * w * w * u2_rad - p.tail_inflow_n_s_m * w * (v_body_m_s - p.tail_arm_m * r_rad_s)


def body_wrench(p: Vario2010Params, w_rad_s, u_abs, vel_frd, rates_frd, v_raf_m_s=0.0):
    """Body forces [N] and moments [N m] (FRD) and the rotor's (Cmot, CM) for absolute inputs
    ``u_abs`` = [u1 th0, u2 tail, u3 lon, u4 lat] (rad)."""
    u1, u2, u3, u4 = u_abs
    ub, vb, wb = vel_frd
    pr, qr, rr = rates_frd
    t, cm, dvi = main_rotor(p, w_rad_s, u1, wb, v_raf_m_s)
    tm = -t
    a1s = u3 - p.flap_rate_lag_s * qr
    b1s = u4 - p.flap_rate_lag_s * pr
    tt = tail_thrust(p, w_rad_s, u2, vb, rr)
    kx, ky, kz = p.fuselage_drag_kg_m
    fx = tm * a1s - kx * ub * abs(ub)
    fy = -tm * b1s + tt - ky * vb * abs(vb)
    fz = tm + dvi - kz * wb * abs(wb)
    ka, kb = p.hub_stiffness_nm_rad
    cmot = p.k_mot_nm_rad * u1
    lm = (kb + t * p.hub_height_m) * b1s
    mm = (ka + t * p.hub_height_m) * a1s
    nm = -p.tail_arm_m * tt - cmot
    return (fx, fy, fz), (lm, mm, nm), cmot, cm


def inputs_for(p: Vario2010Params, w_rad_s: float, tm_n: float, omega_dot_frd, vel_frd, rates_frd) -> np.ndarray:
    """Absolute inputs [u1, u2, u3, u4] realising main-rotor thrust TM (N, negative up) and body
    angular acceleration ``omega_dot_frd`` at the state (nominal model, no gust): the exact inverse
    of ``body_wrench``'s thrust and moment equations."""
    jx, jy, jz = p.inertia_kg_m2
    pr, qr, rr = rates_frd
    _, vb, wb = vel_frd
    w = max(w_rad_s, 1.0)
    t = -tm_n
    u1 = (t + p.k_inflow * w * (p.v_hover_m_s - wb)) / (p.k_thrust * w * w)
    pd, qd, rd = omega_dot_frd
    # J Omega' = -Omega x J Omega + [L, M, N]
    l_des = jx * pd - (jy - jz) * qr * rr
    m_des = jy * qd - (jz - jx) * pr * rr
    n_des = jz * rd - (jx - jy) * pr * qr
    ka, kb = p.hub_stiffness_nm_rad
    u4 = l_des / (kb + t * p.hub_height_m) + p.flap_rate_lag_s * pr
    u3 = m_des / (ka + t * p.hub_height_m) + p.flap_rate_lag_s * qr
    tt = -(n_des + p.k_mot_nm_rad * u1) / p.tail_arm_m
    u2 = (tt + p.tail_inflow_n_s_m * w * (vb - p.tail_arm_m * rr)) / (p.tail_thrust_n_s2_rad * w * w)
    return np.array([u1, u2, u3, u4])


# state layout of the 7-DOF plant: 12 rigid-body states + main-rotor speed W
N_STATES = 13


def derivatives(p: Vario2010Params, x, u_abs, v_raf_m_s: float = 0.0, ext_force_frd=None, ext_moment_frd=None) -> list:
    """x' of the 13-state model x = [pos_ned, vel_ned, roll, pitch, yaw, p, q, r, W]."""
    _, _, _, vn, ve, vd, phi, th, psi, pr, qr, rr, w = x
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(th), math.cos(th)
    sp, cp = math.sin(psi), math.cos(psi)
    r11, r12, r13 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    r21, r22, r23 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    r31, r32, r33 = -st, sf * ct, cf * ct
    ub = r11 * vn + r21 * ve + r31 * vd
    vb = r12 * vn + r22 * ve + r32 * vd
    wb = r13 * vn + r23 * ve + r33 * vd
    (fx, fy, fz), (lm, mm, nm), cmot, cm = body_wrench(p, w, u_abs, (ub, vb, wb), (pr, qr, rr), v_raf_m_s)
    if ext_force_frd is not None:
        fx, fy, fz = fx + ext_force_frd[0], fy + ext_force_frd[1], fz + ext_force_frd[2]
    if ext_moment_frd is not None:
        lm, mm, nm = lm + ext_moment_frd[0], mm + ext_moment_frd[1], nm + ext_moment_frd[2]
    m = p.mass_kg
    jx, jy, jz = p.inertia_kg_m2
    pd = ((jy - jz) * qr * rr + lm) / jx
    qd = ((jz - jx) * pr * rr + mm) / jy
    rd = ((jx - jy) * pr * qr + nm) / jz
    tt = st / ct
    return [
        vn,
        ve,
        vd,
        (r11 * fx + r12 * fy + r13 * fz) / m,
        (r21 * fx + r22 * fy + r23 * fz) / m,
        p.g_m_s2 + (r31 * fx + r32 * fy + r33 * fz) / m,
        pr + sf * tt * qr + cf * tt * rr,
        cf * qr - sf * rr,
        (sf * qr + cf * rr) / ct,
        pd,
        qd,
        rd,
        (cmot - cm) / p.rotor_inertia_kg_m2 - rd,  # W' = S' - r', I_r S' = Cmot - CM
    ]


@dataclass(frozen=True)
class HoverTrim:
    u_abs_rad: np.ndarray  # [u1, u2, u3, u4]
    roll_rad: float
    pitch_rad: float
    rotor_speed_rad_s: float

    def u_abs_from_protocol(self, u_rad) -> list:
        """Protocol inputs [col, lon, lat, ped] from trim -> absolute [u1, u2, u3, u4]."""
        t = self.u_abs_rad
        return [t[0] + u_rad[0], t[1] - u_rad[3], t[2] + u_rad[1], t[3] + u_rad[2]]

    def protocol_from_u_abs(self, u_abs) -> np.ndarray:
        t = self.u_abs_rad
        return np.array([u_abs[0] - t[0], u_abs[2] - t[2], u_abs[3] - t[3], t[1] - u_abs[1]])


@lru_cache(maxsize=64)
def hover_trim(p: Vario2010Params) -> HoverTrim:
    """Hover equilibrium (zero velocity and rates, yaw 0): solves the 7 equations
    u', v', w', p', q', r', W' = 0 for u1..u4, roll, pitch and W (Newton, numerical Jacobian)."""
    from scipy.optimize import fsolve

    def res(z):
        u1, u2, u3, u4, phi, th, w = z
        xd = derivatives(p, [0, 0, 0, 0, 0, 0, phi, th, 0, 0, 0, 0, w], (u1, u2, u3, u4))
        return [xd[3], xd[4], xd[5], xd[9], xd[10], xd[11], xd[12] / 100.0]

    w0 = 130.0
    th0 = (p.mass_kg * p.g_m_s2 + p.k_inflow * w0 * p.v_hover_m_s) / (p.k_thrust * w0 * w0)
    z0 = [th0, -p.k_mot_nm_rad * th0 / p.tail_arm_m / (p.tail_thrust_n_s2_rad * w0 * w0), 0, 0, 0, 0, w0]
    z, info, ok, msg = fsolve(res, z0, full_output=True, xtol=1e-12)
    if ok != 1 or max(abs(v) for v in res(z)) > 1e-8:
        raise ValueError(f"VARIO hover trim did not converge: {msg}")
    u = np.array(z[:4])
    u.setflags(write=False)
    return HoverTrim(u, float(z[4]), float(z[5]), float(z[6]))


def hover_linearisation(p: Vario2010Params, eps: float = 1e-6) -> dict:
    """Seed-000 linear model (eq. 7) of this plant at hover, by central differences with the rotor
    speed held at trim: Zw, Zcol, A = dOmega'/dOmega, B = dOmega'/dU (U = [col, lon, lat, ped])."""
    tr = hover_trim(p)
    x0 = [0.0] * 6 + [tr.roll_rad, tr.pitch_rad, 0.0, 0.0, 0.0, 0.0, tr.rotor_speed_rad_s]

    def f(dx_idx=None, dx=0.0, du=(0.0, 0.0, 0.0, 0.0)):
        x = list(x0)
        if dx_idx is not None:
            x[dx_idx] += dx
        return np.array(derivatives(p, x, tr.u_abs_from_protocol(du)))

    a = np.zeros((3, 3))
    for j in range(3):
        a[:, j] = (f(9 + j, eps)[9:12] - f(9 + j, -eps)[9:12]) / (2 * eps)
    b = np.zeros((3, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps
        b[:, j] = (f(du=tuple(e))[9:12] - f(du=tuple(-e))[9:12]) / (2 * eps)
    # vertical channel along NED z (level attitude: body z ~ NED z)
    z_w = (f(5, eps)[5] - f(5, -eps)[5]) / (2 * eps)
    e0 = np.array([eps, 0, 0, 0])
    z_col = (f(du=tuple(e0))[5] - f(du=tuple(-e0))[5]) / (2 * eps)
    return {
        "gravity_m_s2": p.g_m_s2,
        "mass_kg": p.mass_kg,
        "inertia_kg_m2": list(p.inertia_kg_m2),
        "z_w_1_s": float(z_w),
        "z_col_m_rad_s2": float(z_col),
        "a_matrix_1_s": a.tolist(),
        "b_matrix_1_s2": b.tolist(),
    }
