"""Seed 000 plant (Wang, Yu, Li, Liu 2019, eq. 7), NED inertial / FRD body frame.

    P' = V
    V' = g e3 + R(Theta) e3 (-g + Zw w + Zcol dcol) + R Fd / m
    Theta' = H(Theta) Omega
    Omega' = -J^-1 (Omega x J Omega) + A Omega + B U + J^-1 tau_d

State x = [x, y, z, u, v, w, phi, theta, psi, p, q, r] (NED position m, NED velocity m/s,
ZYX Euler rad, body rates rad/s); input U = [dcol, dlon, dlat, dped] (rad, deviations from hover
trim). As in the paper, Zw multiplies the inertial vertical velocity w.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from heliflight.models.wang2019 import Wang2019Params

from sitl.disturbances import DisturbanceCache

N_STATES = 12
STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")


DisturbanceFn = Callable[[float], Sequence[float]]


class Wang2019Plant:
    """x' = f(t, x, u) for eq. (7) with a disturbance function d(t) -> (Fd[3] N, tau_d[3] N m)."""

    n_states = N_STATES
    state_names = STATE_NAMES

    def __init__(self, params: Wang2019Params, disturbance: DisturbanceFn | None = None,
                 nominal: Wang2019Params | None = None):
        self.params = params
        self.nominal = nominal or params
        self.disturbance = disturbance
        self._dist = DisturbanceCache(disturbance)

    def __call__(self, t: float, x: Sequence[float], u: Sequence[float]) -> list:
        p_ = self.params
        g = p_.g_m_s2
        jx, jy, jz = p_.inertia_kg_m2
        (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = p_.a_1_s
        b1, b2, b3 = p_.b_1_s2
        _, _, _, vx, vy, vz, phi, th, psi, p, q, r = x
        ucol, ulon, ulat, uped = u
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(th), math.cos(th)
        sp, cp = math.sin(psi), math.cos(psi)
        r13 = cf * st * cp + sf * sp
        r23 = cf * st * sp - sf * cp
        r33 = cf * ct
        tm = -g + p_.z_w_1_s * vz + p_.z_col_m_rad_s2 * ucol
        ax = r13 * tm
        ay = r23 * tm
        az = g + r33 * tm
        pd = (jy - jz) / jx * q * r + a11 * p + a12 * q + a13 * r
        qd = (jz - jx) / jy * p * r + a21 * p + a22 * q + a23 * r
        rd = (jx - jy) / jz * p * q + a31 * p + a32 * q + a33 * r
        pd += b1[0] * ucol + b1[1] * ulon + b1[2] * ulat + b1[3] * uped
        qd += b2[0] * ucol + b2[1] * ulon + b2[2] * ulat + b2[3] * uped
        rd += b3[0] * ucol + b3[1] * ulon + b3[2] * ulat + b3[3] * uped
        d = self._dist(t)
        if d is not None:
            fx, fy, fz, lx, my, nz = d
            m = p_.mass_kg
            r11, r21, r31 = ct * cp, ct * sp, -st
            r12 = sf * st * cp - cf * sp
            r22 = sf * st * sp + cf * cp
            r32 = sf * ct
            ax += (r11 * fx + r12 * fy + r13 * fz) / m
            ay += (r21 * fx + r22 * fy + r23 * fz) / m
            az += (r31 * fx + r32 * fy + r33 * fz) / m
            pd += lx / jx
            qd += my / jy
            rd += nz / jz
        tt = st / ct
        return [
            vx,
            vy,
            vz,
            ax,
            ay,
            az,
            p + sf * tt * q + cf * tt * r,
            cf * q - sf * r,
            (sf * q + cf * r) / ct,
            pd,
            qd,
            rd,
        ]

    @staticmethod
    def rigid_state(x: Sequence[float]) -> list:
        return list(x[:12])

    @staticmethod
    def initial_state(rigid12: Sequence[float]) -> list:
        return [float(v) for v in rigid12]

    def true_disturbances(self, t: float, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """Lumped disturbances d1..d6 (seed 000 names) as seen by a controller holding ``nominal``.

        d = (true derivative) - (nominal model term h), i.e. external disturbance plus the effect of
        parameter error, on the channels w', r', u', v', p', q' (what the observers estimate).
        """
        xd = self(t, x, u)
        h = Wang2019Plant(self.nominal, None)(t, x, u)
        return np.array([xd[5] - h[5], xd[11] - h[11], xd[3] - h[3], xd[4] - h[4], xd[9] - h[9], xd[10] - h[10]])


def make_plant(profile, rng: np.random.Generator, perturb_fraction: float, disturbance) -> Wang2019Plant:
    """Truth plant of a wang2019 profile: parameters perturbed by U(+-perturb_fraction) each."""
    nominal = Wang2019Params.from_profile(profile)
    truth = nominal.perturbed(rng, perturb_fraction) if perturb_fraction > 0 else nominal
    return Wang2019Plant(truth, disturbance, nominal=nominal)
