"""Singularity-free backstepping law of seed 001 (Zou & Huo 2016, Sec. 4), in the paper's frame.

The law runs in the paper's frames (inertial z-up, body FLU; converted from NED/FRD at the entry of
``update`` with ``heliflight.frames``, back at the exit). Errors are actual minus desired, as the paper.

Position loop (Sec. 4.1): p_e = p - p_r, pbar_e = p_e - eta, alpha_p = -c_p pbar_e + p_r' (22),
  vbar_e = v - alpha_p - eta',
  auxiliary system (26): eta'' = -a_eta tanh(k_eta eta + l_eta eta') - b_eta tanh(l_eta eta') + D_eta,
                         D_eta = -(c_p^2 - 1) pbar_e + (c_p + c_v) vbar_e,  eta(0) = eta'(0) = 0,
  position law (28):     u = -a_eta tanh(k_eta eta + l_eta eta') - b_eta tanh(l_eta eta')
                             + g e3 + p_r'' - Tanh(vbar_e / eps) sigma,
  thrust and command attitude (29), (31): T_m = m |u|, R3c = m u / T_m.
Reduced attitude (Sec. 4.3.1): Rbar3 = [R13, R23], Rbar3' = Rhat omega_bar (11),
  Rhat = [[-R12, R11], [-R22, R21]], k_R = 1 - |Rbar3c|, k_R' by (46), barrier virtual control (35):
  alpha_R = Rhat^-1 [-(c_R + |k_R'|/k_R) Rbar3e + Rbar3c' - b_R T_m (k_R^2 - |Rbar3e|^2)/m vhat_e],
  vhat_e = [vbar_ex - (R13+R13c)/(R33+R33c) vbar_ez, vbar_ey - (R23+R23c)/(R33+R33c) vbar_ez].
Yaw (39): alpha_psi = (C_theta/C_phi) (-c_psi psi_e + psi_r' - (S_phi/C_theta) omega_y).
Torque law (43): tau_g = -c_w w_e + w x J w + J alpha_g' - rho - Tanh(w_e/eps) varsigma,
  w_e = w - [alpha_R; alpha_psi], rho = [Rhat^T Rbar3e / (b_R (k_R^2 - |Rbar3e|^2)); (C_phi/C_theta) psi_e].
Inputs (44): [T_t, a, b] = A_tau^-1 (tau_g - tau_B) (own airframe model, then the actuator map).
  On other airframes: the law asks for the body angular acceleration J^-1 (tau_g - w x J w) and the
  specific thrust -T_m/m, realised by ``heliflight.control.allocation`` (profile's linear_model).

Command filters (Remark 2): Rbar3c' and alpha_g' are the derivative outputs of two second-order
command filters (``CommandFilter``, Farrell et al. 2009), named ``r3c_filter`` and ``alpha_filter``.
Named approximations (not in the paper):
- eta is integrated with RK4 over each control period with p_e, v_e held (zero-order hold).
- The barrier denominator k_R^2 - |Rbar3e|^2 is floored at ``BARRIER_FLOOR`` k_R^2 so that a sampled
  excursion past the barrier gives a large finite correction instead of a sign flip.
- The flapping lag of the plant is inverted quasi-statically (heliflight.models.zouhuo2016).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.control.allocation import LinearAllocation
from heliflight.control.command_filter import CommandFilter
from heliflight.frames import rotation_body_to_ned, wrap_pi, zup_from_ned
from heliflight.models.zouhuo2016 import (
    HoverTrim,
    ZouHuo2016Params,
    actuator_inputs,
    hover_trim,
    simplified_torque_model,
)
from heliflight.profile import ProfileError
from heliflight.types import ControlCommand, ObserverStatus, Reference, StateEstimate

BARRIER_FLOOR = 1e-3



@dataclass(frozen=True)
class ZouHuoGains:
    c_p: float
    c_v: float
    c_r: float
    b_r: float
    c_psi: float
    c_omega: float
    k_eta: float
    l_eta: float
    alpha_eta: float
    beta_eta: float
    epsilon: float
    sigma_m_s2: tuple[float, float, float]
    varsigma_nm: tuple[float, float, float]
    filter_omega_rad_s: float
    filter_zeta: float

    @classmethod
    def from_section(cls, s) -> "ZouHuoGains":
        vals = {k: s[k] for k in cls.__dataclass_fields__}
        vals["sigma_m_s2"] = tuple(float(v) for v in s.sigma_m_s2)
        vals["varsigma_nm"] = tuple(float(v) for v in s.varsigma_nm)
        return cls(**vals)


def _zup_flu_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """The paper's R (7), FLU body -> z-up inertial, from our NED/FRD Euler angles: T R_ned T."""
    r_ned = rotation_body_to_ned(roll_rad, pitch_rad, yaw_rad)
    return zup_from_ned(zup_from_ned(r_ned).T).T


class ZouHuoController:
    """Zou-Huo law; ``output`` is "own" (zouhuo2016 model inverse) or "linear" (LinearAllocation)."""

    def __init__(self, gains: ZouHuoGains, g_m_s2: float, mass_kg: float, inertia_flu_kg_m2, u_min_rad, u_max_rad,
                 own: tuple[ZouHuo2016Params, HoverTrim] | None = None, allocation: LinearAllocation | None = None,
                 name: str = "zouhuo"):
        if (own is None) == (allocation is None):
            raise ValueError("give exactly one of own (model, trim) or allocation")
        self.gains = gains
        self.name = name
        self.g = float(g_m_s2)
        self.m = float(mass_kg)
        self.J = np.asarray(inertia_flu_kg_m2, dtype=float)
        self.J_inv = np.linalg.inv(self.J)
        self.u_min = np.asarray(u_min_rad, dtype=float)
        self.u_max = np.asarray(u_max_rad, dtype=float)
        self.own = own
        self.allocation = allocation
        self.r3c_filter = CommandFilter(gains.filter_omega_rad_s, gains.filter_zeta, "r3c_filter")
        self.alpha_filter = CommandFilter(gains.filter_omega_rad_s, gains.filter_zeta, "alpha_filter")
        self._sigma = np.array(gains.sigma_m_s2)
        self._varsigma = np.array(gains.varsigma_nm)
        self.reset()

    @classmethod
    def from_profile(cls, profile, name: str = "zouhuo") -> "ZouHuoController":
        gains = ZouHuoGains.from_section(profile.gains(name))
        g = gains
        # (32) with delta = 0: the command attitude stays non-singular only if this holds
        if not g.alpha_eta + g.beta_eta + g.sigma_m_s2[2] < 9.81:
            raise ProfileError(
                f"{profile.source_path}: key 'controllers.{name}': alpha_eta + beta_eta + sigma_z must be "
                f"below g (Zou & Huo eq. 32), got {g.alpha_eta + g.beta_eta + g.sigma_m_s2[2]:g}"
            )
        if profile.model == "zouhuo2016":
            p = ZouHuo2016Params.from_profile(profile)
            return cls(gains, p.g_m_s2, p.mass_kg, p.inertia_flu(), profile.u_min_rad, profile.u_max_rad,
                       own=(p, hover_trim(p)), name=name)
        alloc = LinearAllocation.from_profile(profile)
        lp = alloc.params
        return cls(gains, lp.g_m_s2, lp.mass_kg, np.diag(lp.inertia_kg_m2), profile.u_min_rad, profile.u_max_rad,
                   allocation=alloc, name=name)

    # -- controller interface --------------------------------------------------------------

    def reset(self) -> None:
        self.eta = np.zeros(3)
        self.eta_dot = np.zeros(3)
        self._started = False
        self.r3c_filter.reset()
        self.alpha_filter.reset()
        self.last_barrier_margin = math.nan  # k_R - |Rbar3e| of the last step (Lemma 5 (ii))

    def feedback_applied(self, u_applied_rad) -> None:
        """No observer and no integrator act on the input: nothing to correct."""

    def observer_status(self) -> ObserverStatus:
        return ObserverStatus(names=(), d_hat=np.zeros(0), d_hat_dot=np.zeros(0))

    # -- internals -----------------------------------------------------------------------

    def _eta_rhs(self, eta, eta_d, pe, ve):
        G = self.gains
        pbar = pe - eta
        vbar = ve + G.c_p * pbar - eta_d  # v - alpha_p - eta'
        d_eta = -(G.c_p**2 - 1.0) * pbar + (G.c_p + G.c_v) * vbar
        acc = -G.alpha_eta * np.tanh(G.k_eta * eta + G.l_eta * eta_d) - G.beta_eta * np.tanh(G.l_eta * eta_d) + d_eta
        return eta_d, acc

    def _integrate_eta(self, pe, ve, dt):
        e, ed = self.eta, self.eta_dot
        k1 = self._eta_rhs(e, ed, pe, ve)
        k2 = self._eta_rhs(e + 0.5 * dt * k1[0], ed + 0.5 * dt * k1[1], pe, ve)
        k3 = self._eta_rhs(e + 0.5 * dt * k2[0], ed + 0.5 * dt * k2[1], pe, ve)
        k4 = self._eta_rhs(e + dt * k3[0], ed + dt * k3[1], pe, ve)
        self.eta = e + dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        self.eta_dot = ed + dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:  # noqa: C901
        G = self.gains
        dt = float(dt_s) if self._started else 0.0
        # ---- into the paper's frame (z-up inertial, FLU body) ----
        p = zup_from_ned(est.pos_ned_m)
        v = zup_from_ned(est.vel_ned_m_s)
        om = zup_from_ned(est.rates_frd_rad_s)  # FRD -> FLU: same sign flip
        R = _zup_flu_rotation(*(float(a) for a in est.euler_rad))
        phi = float(est.euler_rad[0])
        theta = -float(est.euler_rad[1])  # paper's Euler angles: (phi, -theta, -psi) of ours
        psi = -float(est.euler_rad[2])
        pr = [zup_from_ned(ref.pos_ned_m[k]) for k in range(3)]
        psi_r = -ref.yaw_rad

        # ---- position loop (22), (26), (28), (29), (31) ----
        pe = p - pr[0]
        ve = v - pr[1]
        if dt > 0.0:
            self._integrate_eta(pe, ve, dt)
        self._started = True
        eta, eta_d = self.eta, self.eta_dot
        pbar = pe - eta
        vbar = ve + G.c_p * pbar - eta_d
        u = (
            -G.alpha_eta * np.tanh(G.k_eta * eta + G.l_eta * eta_d)
            - G.beta_eta * np.tanh(G.l_eta * eta_d)
            + np.array([0.0, 0.0, self.g])
            + pr[2]
            - np.tanh(vbar / G.epsilon) * self._sigma
        )
        u_norm = float(np.linalg.norm(u))
        tm = self.m * u_norm
        r3c = u / u_norm

        # ---- reduced attitude, barrier (33)-(35), (46) ----
        r3c_bar = r3c[:2]
        r3_bar = np.array([R[0, 2], R[1, 2]])
        r3c_norm = float(np.linalg.norm(r3c_bar))
        k_r = 1.0 - r3c_norm
        r3e = r3_bar - r3c_bar
        _, r3c_dot = self.r3c_filter.update(r3c_bar, dt)
        k_r_dot = -float(r3c_bar @ r3c_dot) / r3c_norm if r3c_norm > 0.0 else 0.0
        e2 = float(r3e @ r3e)
        den = max(k_r * k_r - e2, BARRIER_FLOOR * k_r * k_r)
        self.last_barrier_margin = k_r - math.sqrt(e2)
        r_hat = np.array([[-R[0, 1], R[0, 0]], [-R[1, 1], R[1, 0]]])
        s33 = R[2, 2] + r3c[2]
        v_hat = np.array([vbar[0] - (R[0, 2] + r3c[0]) / s33 * vbar[2], vbar[1] - (R[1, 2] + r3c[1]) / s33 * vbar[2]])
        rhs = -(G.c_r + abs(k_r_dot) / k_r) * r3e + r3c_dot - G.b_r * tm * den / self.m * v_hat
        alpha_r = np.linalg.solve(r_hat, rhs)

        # ---- yaw (39) ----
        sf, cf, ct = math.sin(phi), math.cos(phi), math.cos(theta)
        psi_e = wrap_pi(psi - float(psi_r[0]))
        alpha_psi = (ct / cf) * (-G.c_psi * psi_e + float(psi_r[1]) - (sf / ct) * om[1])

        # ---- angular velocity loop (43) ----
        alpha_g = np.array([alpha_r[0], alpha_r[1], alpha_psi])
        _, alpha_g_dot = self.alpha_filter.update(alpha_g, dt)
        om_e = om - alpha_g
        rho = np.concatenate((r_hat.T @ r3e / (G.b_r * den), [(cf / ct) * psi_e]))
        robust = -G.c_omega * om_e - rho - np.tanh(om_e / G.epsilon) * self._varsigma
        gyro = np.cross(om, self.J @ om)
        tau_g = robust + gyro + self.J @ alpha_g_dot

        # ---- inputs (44) ----
        if self.own is not None:
            params, trim = self.own
            a_tau, tau_b = simplified_torque_model(params, tm)
            tt, a, b = np.linalg.solve(a_tau, tau_g - tau_b)
            w_up_body = float(R[:, 2] @ v)
            u_unsat = actuator_inputs(params, trim, tm, tt, a, b, w_up_body, om)
            u_sat = np.clip(u_unsat, self.u_min, self.u_max)
        else:
            om_dot_flu = alpha_g_dot + self.J_inv @ robust
            u_unsat, u_sat = self.allocation.inputs(
                -tm / self.m, zup_from_ned(om_dot_flu), float(est.vel_ned_m_s[2]), est.rates_frd_rad_s
            )
        return ControlCommand(
            u_rad=u_sat,
            u_unsat_rad=u_unsat,
            rates_sp_frd_rad_s=zup_from_ned(alpha_g),
            thrust_per_mass_m_s2=-tm / self.m,
            saturated=tuple(bool(s != v_) for s, v_ in zip(u_sat, u_unsat)),
        )

