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
        self._a_rows, self._b_rows = self._a.tolist(), self._b.tolist()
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
        p, q, r = (float(v) for v in rates_frd_rad_s)
        dcol = self.dcol_for_thrust(tm_m_s2, w_ned_m_s)
        gyro = self._gyro(p, q, r)
        a, b = self._a_rows, self._b_rows
        rhs = [float(od) - gy - (ai[0] * p + ai[1] * q + ai[2] * r) - bi[0] * dcol
               for od, gy, ai, bi in zip(omega_dot_frd_rad_s2, gyro, a, b)]
        u = np.array([dcol, *(m[0] * rhs[0] + m[1] * rhs[1] + m[2] * rhs[2] for m in self._b_cyc_ped_inv_rows)])
        return u, np.minimum(np.maximum(u, self.u_min), self.u_max)

    def omega_dot(self, u_rad, rates_frd_rad_s) -> np.ndarray:
        """Forward model: Omega' of eq. (7) for inputs U (e.g. saturated ones) at the current rates."""
        om = np.asarray(rates_frd_rad_s, dtype=float)
        return np.array(self._gyro(*om.tolist())) + self._a @ om + self._b @ np.asarray(u_rad, dtype=float)
