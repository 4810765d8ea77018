"""Input allocation through the seed-000 linear model of any airframe (its profile's linear_model).

Laws designed on other models (thrust + torque or flapping inputs) fly every airframe by asking
for a specific thrust and a body angular acceleration and letting this map them to the actuator
inputs U = [dcol, dlon, dlat, dped] (rad from hover trim) through eq. (7) of seed 000:
    Tm = -g + Zw w + Zcol dcol,   Omega' = -J^-1 (Omega x J Omega) + A Omega + B U.
"""
from __future__ import annotations

import numpy as np

from heliflight.models.wang2019 import Wang2019Params


class LinearAllocation:
    def __init__(self, params: Wang2019Params, u_min_rad, u_max_rad):
        self.params = params
        self.u_min = np.asarray(u_min_rad, dtype=float)
        self.u_max = np.asarray(u_max_rad, dtype=float)
        self._a = np.array(params.a_1_s)
        self._b = np.array(params.b_1_s2)
        self._j = np.array(params.inertia_kg_m2)
        # angular acceleration from [dlon, dlat, dped] once dcol is fixed
        self._b_cyc_ped = self._b[:, 1:4]
        if abs(np.linalg.det(self._b_cyc_ped)) < 1e-12:
            raise ValueError("linear model B[:, 1:4] is singular: cannot allocate cyclic/pedal")
        self._b_cyc_ped_inv = np.linalg.inv(self._b_cyc_ped)
        self._a_rows, self._b_col0 = self._a.tolist(), self._b[:, 0].tolist()
        self._b_cyc_ped_inv_rows = self._b_cyc_ped_inv.tolist()

    @classmethod
    def from_profile(cls, profile) -> "LinearAllocation":
        return cls(Wang2019Params.from_profile(profile), profile.u_min_rad, profile.u_max_rad)

    def dcol_for_thrust(self, tm_m_s2: float, w_ned_m_s: float) -> float:
        """dcol giving specific thrust Tm (m/s^2 along body z, negative = up)."""
        p = self.params
        return (tm_m_s2 + p.g_m_s2 - p.z_w_1_s * w_ned_m_s) / p.z_col_m_rad_s2

    def _gyro(self, p: float, q: float, r: float) -> tuple[float, float, float]:
        """-J^-1 (Omega x J Omega), in scalars (numpy's cross costs more than the arithmetic)."""
        jx, jy, jz = self.params.inertia_kg_m2
        jp, jq, jr = jx * p, jy * q, jz * r
        return -(q * jr - r * jq) / jx, -(r * jp - p * jr) / jy, -(p * jq - q * jp) / jz

    def inputs(self, tm_m_s2: float, omega_dot_frd_rad_s2, w_ned_m_s: float, rates_frd_rad_s) -> tuple[np.ndarray, np.ndarray]:
        """(U unsaturated, U saturated) realising Tm and Omega' = omega_dot at the current state
        (scalar arithmetic on the 3x3 model: this runs in every control step of several laws)."""
        p, q, r = np.asarray(rates_frd_rad_s, dtype=float).tolist()
        od0, od1, od2 = np.asarray(omega_dot_frd_rad_s2, dtype=float).tolist()
        dcol = self.dcol_for_thrust(tm_m_s2, w_ned_m_s)
        g0, g1, g2 = self._gyro(p, q, r)
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self._a_rows
        b0, b1, b2 = self._b_col0
        rhs0 = od0 - g0 - (a00 * p + a01 * q + a02 * r) - b0 * dcol
        rhs1 = od1 - g1 - (a10 * p + a11 * q + a12 * r) - b1 * dcol
        rhs2 = od2 - g2 - (a20 * p + a21 * q + a22 * r) - b2 * dcol
        u = np.array([dcol, *(m0 * rhs0 + m1 * rhs1 + m2 * rhs2 for m0, m1, m2 in self._b_cyc_ped_inv_rows)])
        return u, np.minimum(np.maximum(u, self.u_min), self.u_max)

    def omega_dot(self, u_rad, rates_frd_rad_s) -> np.ndarray:
        """Forward model: Omega' of eq. (7) for inputs U (e.g. saturated ones) at the current rates."""
        om = np.asarray(rates_frd_rad_s, dtype=float)
        return np.array(self._gyro(*om.tolist())) + self._a @ om + self._b @ np.asarray(u_rad, dtype=float)
