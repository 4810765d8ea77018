"""Seed 002 plant: VARIO Benzin Trainer, 7 DOF (Martini, Leonard, Abba 2010, Sec. 2; Vilchis 2001).

State x (13) = [pos_ned_m(3), vel_ned_m_s(3), roll, pitch, yaw (rad), p, q, r (rad/s, FRD),
W main-rotor speed (rad/s)]; the rotor azimuth itself does not enter the dynamics and is not carried.
Input u = [col, lon, lat, ped] rad from hover trim (plant protocol), mapped to the paper's
u1 (main collective, also engine torque Cmot = k_mot u1), u2 (tail collective), u3 (longitudinal)
and u4 (lateral cyclic) by ``HoverTrim.u_abs_from_protocol``. Equations: heliflight/models/vario2010.py.

Disturbance: an object with ``induced_velocity_m_s(t)`` (the vertical gust of eqs. 5-7,
``sitl.gusts.InducedVelocityGust``) enters through the induced velocity; any other disturbance
callable d(t) -> (Fd[3] N, tau_d[3] N m) in body FRD (seed 000's) is applied as external forces.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from heliflight.models.vario2010 import N_STATES, Vario2010Params, derivatives, hover_trim

STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "rotor_speed")


class Vario2010Plant:
    n_states = N_STATES
    state_names = STATE_NAMES

    def __init__(self, params: Vario2010Params, disturbance=None, nominal: Vario2010Params | None = None):
        self.params = params
        self.nominal = nominal or params
        self.trim = hover_trim(self.nominal)  # the airframe's rigging: inputs are deviations from it
        self.disturbance = disturbance
        self._gust = getattr(disturbance, "induced_velocity_m_s", None)
        self.external_force_frd_n = (0.0, 0.0, 0.0)  # body FRD [N] added to the forces (plant protocol)

    def __call__(self, t: float, x: Sequence[float], u: Sequence[float]) -> list:
        u_abs = self.trim.u_abs_from_protocol(u)
        fe = self.external_force_frd_n
        if self._gust is not None:
            return derivatives(self.params, x, u_abs, v_raf_m_s=self._gust(t), ext_force_frd=fe if any(fe) else None)
        if self.disturbance is not None:
            d = self.disturbance(t)
            f = (d[0] + fe[0], d[1] + fe[1], d[2] + fe[2]) if any(fe) else d[0:3]
            return derivatives(self.params, x, u_abs, ext_force_frd=f, ext_moment_frd=d[3:6])
        return derivatives(self.params, x, u_abs, ext_force_frd=fe if any(fe) else None)

    @staticmethod
    def rigid_state(x: Sequence[float]) -> list:
        return list(x[:12])

    def initial_state(self, rigid12: Sequence[float]) -> list:
        """Rigid-body state plus the rotor at its hover trim speed (~130 rad/s)."""
        return [float(v) for v in rigid12] + [self.trim.rotor_speed_rad_s]

    @staticmethod
    def rotor_speed_rad_s(x: Sequence[float]) -> float:
        return float(x[12])

    def true_disturbances(self, t: float, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """No seed-000 lumped disturbances are defined for this model (NaN, plant protocol)."""
        return np.full(6, math.nan)


def make_plant(profile, rng: np.random.Generator, perturb_fraction: float, disturbance) -> Vario2010Plant:
    """Truth plant of a vario2010 profile: parameters perturbed by U(+-perturb_fraction) each."""
    nominal = Vario2010Params.from_profile(profile)
    truth = nominal.perturbed(rng, perturb_fraction) if perturb_fraction > 0 else nominal
    return Vario2010Plant(truth, disturbance, nominal=nominal)
