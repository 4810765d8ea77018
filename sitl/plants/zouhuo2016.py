"""Seed 001 plant (Zou & Huo 2016): rigid body driven by main/tail rotor thrust and flapping.

Dynamics (paper eqs. 8, 9, 13, 14 with the full forces/torques of Sec. 3.1, not the simplified
(15)-(16)), integrated in NED/FRD:
    p' = v,   v' = g e3 + R (f_frd + Fd) / m,   Theta' = H(Theta) Omega,
    J_frd Omega' = -Omega x J_frd Omega + tau_frd + tau_d,
    a' = (a_ss - a)/tau_f - q_flu,  b' = (b_ss - b)/tau_f - p_flu     (flapping lag, Mettler 2003)
with f, tau from ``heliflight.models.zouhuo2016.rotor_force_torque_flu`` (paper frame, FLU). The one
place where the paper's frame meets ours: FLU -> FRD is x -> x, y -> -y, z -> -z (the same rotation
of pi about x as z-up -> NED, ``heliflight.frames.ned_from_zup``), applied to f, tau, Omega and J.

State x = [12 rigid-body states (NED position, NED velocity, ZYX Euler, FRD rates), a, b]; input
u = [col, lon, lat, ped] rad from the hover trim of the NOMINAL model (the rigging), so a perturbed
truth is slightly off-trim at u = 0, as a real airframe would be.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from heliflight.frames import ned_from_zup
from heliflight.models.wang2019 import Wang2019Params
from heliflight.models.zouhuo2016 import HoverTrim, ZouHuo2016Params, hover_trim, rotor_force_torque_flu, rotor_inputs
from sitl.disturbances import DisturbanceCache
from sitl.plants.wang2019 import Wang2019Plant

N_STATES = 14
STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "flap_a", "flap_b")


class ZouHuo2016Plant:
    n_states = N_STATES
    state_names = STATE_NAMES

    def __init__(self, params: ZouHuo2016Params, trim: HoverTrim, disturbance=None,
                 linear_nominal: Wang2019Params | None = None):
        self.params = params
        self.trim = trim
        self.disturbance = disturbance
        self.linear_nominal = linear_nominal
        j_frd = ned_from_zup(ned_from_zup(params.inertia_flu()).T).T  # T J_flu T
        self._j = j_frd.tolist()
        self._j_inv = np.linalg.inv(j_frd).tolist()
        self._dist = DisturbanceCache(disturbance)
        self.external_force_frd_n = (0.0, 0.0, 0.0)  # body FRD [N] added to Fd (plant protocol)

    def __call__(self, t: float, x: Sequence[float], u: Sequence[float]) -> list:
        pr = self.params
        _, _, _, vx, vy, vz, phi, th, psi, p, q, r, fa, fb = x
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(th), math.cos(th)
        sp, cp = math.sin(psi), math.cos(psi)
        r11, r12, r13 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
        r21, r22, r23 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
        r31, r32, r33 = -st, sf * ct, cf * ct
        w_up_body = -(r13 * vx + r23 * vy + r33 * vz)  # velocity along the shaft, up positive
        tm, tt, a_ss, b_ss = rotor_inputs(pr, self.trim, u, w_up_body)
        f_flu, tau_flu = rotor_force_torque_flu(pr, tm, tt, fa, fb)
        # FLU -> FRD (the single frame conversion of this plant)
        fx, fy, fz = f_flu[0], -f_flu[1], -f_flu[2]
        tx, ty, tz = tau_flu[0], -tau_flu[1], -tau_flu[2]
        d = self._dist(t)
        if d is not None:
            fx, fy, fz = fx + d[0], fy + d[1], fz + d[2]
            tx, ty, tz = tx + d[3], ty + d[4], tz + d[5]
        fe = self.external_force_frd_n
        if any(fe):
            fx, fy, fz = fx + fe[0], fy + fe[1], fz + fe[2]
        m = pr.mass_kg
        ax = (r11 * fx + r12 * fy + r13 * fz) / m
        ay = (r21 * fx + r22 * fy + r23 * fz) / m
        az = pr.g_m_s2 + (r31 * fx + r32 * fy + r33 * fz) / m
        J, Ji = self._j, self._j_inv
        hx = J[0][0] * p + J[0][1] * q + J[0][2] * r
        hy = J[1][0] * p + J[1][1] * q + J[1][2] * r
        hz = J[2][0] * p + J[2][1] * q + J[2][2] * r
        mx = tx - (q * hz - r * hy)
        my = ty - (r * hx - p * hz)
        mz = tz - (p * hy - q * hx)
        pd = Ji[0][0] * mx + Ji[0][1] * my + Ji[0][2] * mz
        qd = Ji[1][0] * mx + Ji[1][1] * my + Ji[1][2] * mz
        rd = Ji[2][0] * mx + Ji[2][1] * my + Ji[2][2] * mz
        tf = pr.flap_time_constant_s
        tt_ = st / ct
        return [
            vx, vy, vz, ax, ay, az,
            p + sf * tt_ * q + cf * tt_ * r,
            cf * q - sf * r,
            (sf * q + cf * r) / ct,
            pd, qd, rd,
            (a_ss - fa) / tf + q,  # - q_flu = + q_frd
            (b_ss - fb) / tf - p,  # - p_flu = - p_frd
        ]

    @staticmethod
    def rigid_state(x: Sequence[float]) -> list:
        return list(x[:12])

    def initial_state(self, rigid12: Sequence[float]) -> list:
        """Rigid state plus flapping at its trim value."""
        return [float(v) for v in rigid12] + [self.trim.flap_a_rad, self.trim.flap_b_rad]

    def true_disturbances(self, t: float, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """Seed-000 lumped disturbances d1..d6 w.r.t. the profile's linear_model (NaN without one)."""
        if self.linear_nominal is None:
            return np.full(6, np.nan)
        xd = self(t, x, u)
        h = Wang2019Plant(self.linear_nominal, None)(t, list(x[:12]), u)
        return np.array([xd[5] - h[5], xd[11] - h[11], xd[3] - h[3], xd[4] - h[4], xd[9] - h[9], xd[10] - h[10]])


def make_plant(profile, rng: np.random.Generator, perturb_fraction: float, disturbance) -> ZouHuo2016Plant:
    """Truth plant of a zouhuo2016 profile: parameters perturbed by U(+-perturb_fraction) each,
    actuator rigging (hover trim) from the nominal parameters."""
    nominal = ZouHuo2016Params.from_profile(profile)
    truth = nominal.perturbed(rng, perturb_fraction) if perturb_fraction > 0 else nominal
    lin = Wang2019Params.from_profile(profile) if profile.linear_model is not None else None
    return ZouHuo2016Plant(truth, hover_trim(nominal), disturbance, linear_nominal=lin)
