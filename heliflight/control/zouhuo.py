"""Singularity-free backstepping law of seed 001 (Zou & Huo 2016, Sec. 4), in the paper's frame.

The law runs in the paper's frames (inertial z-up, body FLU; converted from NED/FRD at the entry of
``update``, back at the exit: the rotation of pi about x of ``heliflight.frames.zup_from_ned``, i.e.
the 2nd and 3rd components flip sign). Errors are actual minus desired, as the paper. ``update`` is
written in scalars (a few hundred float operations: numpy's per-call cost on 2- and 3-vectors was
most of its time).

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
from heliflight.jit import njit

from heliflight.control.allocation import LinearAllocation
from heliflight.control.command_filter import CommandFilter
from heliflight.frames import wrap_pi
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


@njit(cache=True)
def _eta_rhs(eta, eta_d, pe, ve, c_p, cp2_m1, cp_cv, a_eta, b_eta, k_eta, l_eta):
    """(eta', eta'') of the auxiliary system (26) on one axis (the axes are decoupled);
    cp2_m1 = c_p^2 - 1, cp_cv = c_p + c_v."""
    pbar = pe - eta
    vbar = ve + c_p * pbar - eta_d  # v - alpha_p - eta'
    d_eta = -cp2_m1 * pbar + cp_cv * vbar
    return eta_d, -a_eta * math.tanh(k_eta * eta + l_eta * eta_d) - b_eta * math.tanh(l_eta * eta_d) + d_eta


@njit(cache=True)
def _eta_rk4(e, ed, pe, ve, dt, c_p, cp2_m1, cp_cv, a_eta, b_eta, k_eta, l_eta):
    """One RK4 step of (26) over dt on one axis with p_e, v_e held: (eta, eta') at the end."""
    h = 0.5 * dt
    k1e, k1d = _eta_rhs(e, ed, pe, ve, c_p, cp2_m1, cp_cv, a_eta, b_eta, k_eta, l_eta)
    k2e, k2d = _eta_rhs(e + h * k1e, ed + h * k1d, pe, ve, c_p, cp2_m1, cp_cv, a_eta, b_eta, k_eta, l_eta)
    k3e, k3d = _eta_rhs(e + h * k2e, ed + h * k2d, pe, ve, c_p, cp2_m1, cp_cv, a_eta, b_eta, k_eta, l_eta)
    k4e, k4d = _eta_rhs(e + dt * k3e, ed + dt * k3d, pe, ve, c_p, cp2_m1, cp_cv, a_eta, b_eta, k_eta, l_eta)
    return (e + dt / 6.0 * (k1e + 2 * k2e + 2 * k3e + k4e), ed + dt / 6.0 * (k1d + 2 * k2d + 2 * k3d + k4d))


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
        self._J = self.J.tolist()
        self._J_inv = self.J_inv.tolist()
        self._cp2_m1 = gains.c_p**2 - 1.0  # constants of D_eta (26)
        self._cp_cv = gains.c_p + gains.c_v
        _eta_rk4(0.0, 0.0, 0.0, 0.0, 0.01, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0)  # load the compiled step now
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
        self._eta = [0.0, 0.0, 0.0]
        self._eta_dot = [0.0, 0.0, 0.0]
        self._started = False
        self.r3c_filter.reset()
        self.alpha_filter.reset()
        self.last_barrier_margin = math.nan  # k_R - |Rbar3e| of the last step (Lemma 5 (ii))

    @property
    def eta(self) -> np.ndarray:
        """State eta of the auxiliary system (26), z-up [m]."""
        return np.array(self._eta)

    @property
    def eta_dot(self) -> np.ndarray:
        return np.array(self._eta_dot)

    def feedback_applied(self, u_applied_rad) -> None:
        """No observer and no integrator act on the input: nothing to correct."""

    def observer_status(self) -> ObserverStatus:
        return ObserverStatus(names=(), d_hat=np.zeros(0), d_hat_dot=np.zeros(0))

    # -- internals -----------------------------------------------------------------------

    def _integrate_eta(self, pe, ve, dt: float) -> None:
        """RK4 of (26) over dt with p_e, v_e held (named approximation), axis by axis (compiled)."""
        G = self.gains
        for i in range(3):
            self._eta[i], self._eta_dot[i] = _eta_rk4(self._eta[i], self._eta_dot[i], pe[i], ve[i], dt, G.c_p,
                                                      self._cp2_m1, self._cp_cv, G.alpha_eta, G.beta_eta, G.k_eta, G.l_eta)

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:  # noqa: C901
        """One step of the law, in scalars (z-up/FLU components; the equations of the module docstring)."""
        G = self.gains
        dt = float(dt_s) if self._started else 0.0
        # ---- into the paper's frame (z-up inertial, FLU body): flip the 2nd and 3rd components ----
        x, y, z = est.pos_ned_m.tolist()
        vx, vy, vz = est.vel_ned_m_s.tolist()
        v = (vx, -vy, -vz)
        pf, qf, rf = est.rates_frd_rad_s.tolist()
        om = (pf, -qf, -rf)  # FRD -> FLU: same sign flip
        roll, pitch, yaw = est.euler_rad.tolist()
        # the paper's R (7), FLU body -> z-up inertial: T R_ned(Theta) T, T = diag(1, -1, -1)
        sf, cf, st, ct, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch), math.sin(yaw), math.cos(yaw)
        R00, R01, R02 = ct * cp, -(sf * st * cp - cf * sp), -(cf * st * cp + sf * sp)
        R10, R11, R12 = -(ct * sp), sf * st * sp + cf * cp, cf * st * sp - sf * cp
        R22 = cf * ct  # (R20, R21 are not used)
        # paper's Euler angles: (phi, -theta, -psi) of ours
        phi, theta, psi = roll, -pitch, -yaw
        (r0x, r0y, r0z), (r1x, r1y, r1z), (r2x, r2y, r2z) = ref.pos_ned_m[:3].tolist()
        psi_r0, psi_r1 = -float(ref.yaw_rad[0]), -float(ref.yaw_rad[1])

        # ---- position loop (22), (26), (28), (29), (31) ----
        pe = (x - r0x, r0y - y, r0z - z)
        ve = (v[0] - r1x, v[1] + r1y, v[2] + r1z)
        if dt > 0.0:
            self._integrate_eta(pe, ve, dt)
        self._started = True
        eta, eta_d = self._eta, self._eta_dot
        vbar = [ve[i] + G.c_p * (pe[i] - eta[i]) - eta_d[i] for i in range(3)]
        pr2 = (r2x, -r2y, -r2z)
        u = [-G.alpha_eta * math.tanh(G.k_eta * eta[i] + G.l_eta * eta_d[i]) - G.beta_eta * math.tanh(G.l_eta * eta_d[i])
             + (self.g if i == 2 else 0.0) + pr2[i] - math.tanh(vbar[i] / G.epsilon) * G.sigma_m_s2[i] for i in range(3)]
        u_norm = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        tm = self.m * u_norm
        r3c0, r3c1, r3c2 = u[0] / u_norm, u[1] / u_norm, u[2] / u_norm

        # ---- reduced attitude, barrier (33)-(35), (46) ----
        r3c_norm = math.sqrt(r3c0 * r3c0 + r3c1 * r3c1)
        k_r = 1.0 - r3c_norm
        e0, e1 = R02 - r3c0, R12 - r3c1  # Rbar3e
        r3cd0, r3cd1 = self.r3c_filter.update((r3c0, r3c1), dt)[1].tolist()
        k_r_dot = -(r3c0 * r3cd0 + r3c1 * r3cd1) / r3c_norm if r3c_norm > 0.0 else 0.0
        e2 = e0 * e0 + e1 * e1
        den = max(k_r * k_r - e2, BARRIER_FLOOR * k_r * k_r)
        self.last_barrier_margin = k_r - math.sqrt(e2)
        h00, h01, h10, h11 = -R01, R00, -R11, R10  # Rhat (11)
        s33 = R22 + r3c2
        vh0 = vbar[0] - (R02 + r3c0) / s33 * vbar[2]
        vh1 = vbar[1] - (R12 + r3c1) / s33 * vbar[2]
        c_e = G.c_r + abs(k_r_dot) / k_r
        c_v = G.b_r * tm * den / self.m
        b0 = -c_e * e0 + r3cd0 - c_v * vh0
        b1 = -c_e * e1 + r3cd1 - c_v * vh1
        det = h00 * h11 - h01 * h10
        alpha_r0, alpha_r1 = (h11 * b0 - h01 * b1) / det, (h00 * b1 - h10 * b0) / det

        # ---- yaw (39) ----
        sf, cf, ct = math.sin(phi), math.cos(phi), math.cos(theta)
        psi_e = wrap_pi(psi - psi_r0)
        alpha_psi = (ct / cf) * (-G.c_psi * psi_e + psi_r1 - (sf / ct) * om[1])

        # ---- angular velocity loop (43) ----
        alpha_g = (alpha_r0, alpha_r1, alpha_psi)
        alpha_g_dot = self.alpha_filter.update(alpha_g, dt)[1].tolist()
        om_e = [om[i] - alpha_g[i] for i in range(3)]
        bd = G.b_r * den
        rho = ((h00 * e0 + h10 * e1) / bd, (h01 * e0 + h11 * e1) / bd, (cf / ct) * psi_e)
        robust = [-G.c_omega * om_e[i] - rho[i] - math.tanh(om_e[i] / G.epsilon) * G.varsigma_nm[i] for i in range(3)]

        # ---- inputs (44) ----
        J = self._J
        if self.own is not None:
            jw = [J[i][0] * om[0] + J[i][1] * om[1] + J[i][2] * om[2] for i in range(3)]
            gyro = (om[1] * jw[2] - om[2] * jw[1], om[2] * jw[0] - om[0] * jw[2], om[0] * jw[1] - om[1] * jw[0])
            tau_g = np.array([robust[i] + gyro[i] + (J[i][0] * alpha_g_dot[0] + J[i][1] * alpha_g_dot[1]
                                                     + J[i][2] * alpha_g_dot[2]) for i in range(3)])
            params, trim = self.own
            a_tau, tau_b = simplified_torque_model(params, tm)
            tt, a, b = np.linalg.solve(a_tau, tau_g - tau_b)
            w_up_body = R02 * v[0] + R12 * v[1] + R22 * v[2]
            u_unsat = actuator_inputs(params, trim, tm, tt, a, b, w_up_body, om)
            u_sat = np.clip(u_unsat, self.u_min, self.u_max)
        else:
            Ji = self._J_inv
            od = [alpha_g_dot[i] + (Ji[i][0] * robust[0] + Ji[i][1] * robust[1] + Ji[i][2] * robust[2]) for i in range(3)]
            u_unsat, u_sat = self.allocation.inputs(-tm / self.m, (od[0], -od[1], -od[2]), vz, est.rates_frd_rad_s)
        return ControlCommand(
            u_rad=u_sat,
            u_unsat_rad=u_unsat,
            rates_sp_frd_rad_s=np.array([alpha_r0, -alpha_r1, -alpha_psi]),
            thrust_per_mass_m_s2=-tm / self.m,
            saturated=tuple(bool(s != v_) for s, v_ in zip(u_sat, u_unsat)),
        )
