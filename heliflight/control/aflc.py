"""Approximate feedback linearisation with dynamic extension (AFLC), seed 002 Sec. 3.1 (eqs. 9-13).

Approximate translational model (eq. 9; small body forces, drag, downwash and gust neglected):
    m xi'' = R(Theta) e3 TM + m g e3           (NED; TM < 0 is up, along body z)
Dynamic extension (Sec. 3.1): two integrators on TM, the law's own states (TM, TM'), input TM''.
Rotational input: the body angular acceleration Omega' (the paper's change of input variables
tau_bar = M^-1(...) makes Theta'' the input; Omega' is equivalent since Theta'' = H Omega' + H' Omega,
and is what the input maps realise). Differentiating xi twice more (R' = R S(Omega)):
    xi'''' = (1/m) [ r3 TM'' + TM R (Omega' x e3) + 2 R (Omega x e3) TM' + R (Omega x (Omega x e3)) TM ]
    psi''  = (sin phi q' + cos phi r') / cos theta + b_psi
so [xi'''', psi''] = A_e(X) [TM'', p', q', r'] + b(X) (eq. 11) with A_e invertible for TM != 0,
|phi|, |theta| < pi/2. The law w = A_e^-1 (v - b) (after eq. 12) makes the approximate system four
chains of integrators, closed by eq. (13):
    v_p   = Yd'''' - k3 (Y''' - Yd''') - k2 (Y'' - Yd'') - k1 (Y' - Yd') - k0 (Y - Yd)
    v_psi = psi_d'' - c1 (psi' - psi_d') - c0 (psi - psi_d)
with the paper's poles (4 at -10 for translation, 2 at -5 for yaw). Y'' and Y''' come from the model
(eq. 9) with the law's TM, TM' and the measured attitude and rates.

Actuator inputs: the law asks for TM and Omega'. On its own airframe (model vario2010) they are
inverted exactly through the nominal 7-DOF model (heliflight.models.vario2010.inputs_for), with the
main-rotor speed taken from an open-loop copy of the rotor equation I_r S' = k_mot u1 - CM driven by
the applied inputs (no RPM sensor in StateEstimate); on any other airframe through
heliflight.control.allocation.LinearAllocation (the profile's linear_model).
Anti-windup: TM is clamped to the thrust the collective limits allow (then TM' = 0).

Rates output (ours; the paper commands the actuators): the autopilot's rate loop, not the law,
realises Omega'. The rate setpoint is the law's rate trajectory Omega_ref = integral of Omega'
(started at the measured rates, kept within RATE_REF_BAND of them) plus the lead tau Omega' that
makes a first-order rate loop Omega' = (Omega_sp - Omega) / tau realise Omega' at once
(``rate_loop_tau_s``, ~1 / rate-loop P: ArduPilot-class 25 and 12 1/s). The former setpoint
Omega + h Omega' let a P rate loop realise only kp h (0.12 on yaw) of Omega'; AADRC's yaw ESO then
took the missing 88 % for a disturbance and the autopilot's rate integrator closed an extra
integrator around the yaw chain: yaw rate 3.2 rad/s within 2.4 s on the X-Cell SITL.
"""
from __future__ import annotations

import math
import numpy as np

from heliflight.control.allocation import LinearAllocation
from heliflight.frames import rotation_body_to_ned, wrap_pi
from heliflight.models.vario2010 import Vario2010Params, derivatives, hover_trim, inputs_for, main_rotor
from heliflight.types import ControlCommand, ObserverStatus, Reference, StateEstimate

RATE_REF_BAND_RAD_S = 1.0  # |Omega_ref - Omega| limit of the rates-output rate trajectory


def poly_from_poles(poles) -> np.ndarray:
    """Coefficients [k0, k1, ..., k_{n-1}] of prod(s - p_i) = s^n + k_{n-1} s^{n-1} + ... + k0."""
    c = np.real(np.poly(np.asarray(poles, dtype=float)))  # [1, k_{n-1}, ..., k0]
    return c[1:][::-1].copy()


class VarioInputMap:
    """TM and Omega' -> [col, lon, lat, ped] through the nominal VARIO model (seed 002, Table 1)."""

    def __init__(self, params: Vario2010Params, u_min_rad, u_max_rad):
        self.p = params
        self.trim = hover_trim(params)
        self.mass_kg = params.mass_kg
        self.g_m_s2 = params.g_m_s2
        self.u_min = np.asarray(u_min_rad, dtype=float)
        self.u_max = np.asarray(u_max_rad, dtype=float)
        self.reset()

    def reset(self) -> None:
        self.spin_rad_s: float | None = None  # S = r + W, absolute rotor spin
        self._u1_abs = float(self.trim.u_abs_rad[0])

    def thrust_range_n(self) -> tuple[float, float]:
        """(TM_min, TM_max) at hover inflow and trim rotor speed for the collective limits."""
        w, th = self.trim.rotor_speed_rad_s, self.trim.u_abs_rad[0]
        t_hi = main_rotor(self.p, w, th + self.u_max[0], 0.0)[0]
        t_lo = main_rotor(self.p, w, th + self.u_min[0], 0.0)[0]
        return -t_hi, -t_lo

    def advance(self, est: StateEstimate, vel_frd, dt_s: float) -> None:
        """Propagate the rotor-speed model with the input applied over the last interval."""
        r = float(est.rates_frd_rad_s[2])
        if self.spin_rad_s is None:
            self.spin_rad_s = self.trim.rotor_speed_rad_s + r
            return
        w = self.spin_rad_s - r
        _, cm, _ = main_rotor(self.p, w, self._u1_abs, float(vel_frd[2]))
        self.spin_rad_s += dt_s * (self.p.k_mot_nm_rad * self._u1_abs - cm) / self.p.rotor_inertia_kg_m2

    def rotor_speed_rad_s(self, est: StateEstimate) -> float:
        return self.spin_rad_s - float(est.rates_frd_rad_s[2])

    def inputs(self, tm_n: float, omega_dot_frd, est: StateEstimate, vel_frd) -> tuple[np.ndarray, np.ndarray]:
        u_abs = inputs_for(self.p, self.rotor_speed_rad_s(est), tm_n, omega_dot_frd, vel_frd, est.rates_frd_rad_s)
        u = self.trim.protocol_from_u_abs(u_abs)
        return u, np.clip(u, self.u_min, self.u_max)

    def applied(self, u_rad) -> None:
        self._u1_abs = float(self.trim.u_abs_rad[0] + u_rad[0])

    def omega_dot_for(self, u_rad, est: StateEstimate, rot: np.ndarray) -> np.ndarray:
        """Body angular acceleration of the nominal model for inputs ``u_rad`` (forward model)."""
        x = [0.0, 0.0, 0.0, *est.vel_ned_m_s.tolist(), *est.euler_rad.tolist(), *est.rates_frd_rad_s.tolist(),
             self.rotor_speed_rad_s(est)]
        return np.array(derivatives(self.p, x, self.trim.u_abs_from_protocol(u_rad))[9:12])

    def body_force_accel_ned(self, est: StateEstimate, rot: np.ndarray, vel_frd, tm_n: float, u_rad) -> np.ndarray:
        """NED acceleration of the flapping part of the 'small body forces', fxc = TM a1s and
        fyc = -TM b1s (Table 1), which the approximate model (9) neglects, for inputs ``u_rad``."""
        _, _, u3, u4 = self.trim.u_abs_from_protocol(u_rad)
        p, q, _ = (float(v) for v in est.rates_frd_rad_s)
        tau = self.p.flap_rate_lag_s
        f = np.array([tm_n * (u3 - tau * q), -tm_n * (u4 - tau * p), 0.0])
        return rot @ f / self.mass_kg


class LinearInputMap:
    """TM and Omega' -> inputs through a profile's seed-000 linear model (other airframes)."""

    def __init__(self, alloc: LinearAllocation):
        self.alloc = alloc
        self.mass_kg = alloc.params.mass_kg
        self.g_m_s2 = alloc.params.g_m_s2

    def reset(self) -> None:
        pass

    def thrust_range_n(self) -> tuple[float, float]:
        p, a = self.alloc.params, self.alloc
        ends = [self.mass_kg * (-p.g_m_s2 + p.z_col_m_rad_s2 * c) for c in (a.u_min[0], a.u_max[0])]
        return min(ends), max(ends)

    def advance(self, est: StateEstimate, vel_frd, dt_s: float) -> None:
        pass

    def inputs(self, tm_n: float, omega_dot_frd, est: StateEstimate, vel_frd) -> tuple[np.ndarray, np.ndarray]:
        return self.alloc.inputs(tm_n / self.mass_kg, omega_dot_frd, float(est.vel_ned_m_s[2]), est.rates_frd_rad_s)

    def applied(self, u_rad) -> None:
        pass

    def omega_dot_for(self, u_rad, est: StateEstimate, rot: np.ndarray) -> np.ndarray:
        """Omega' = -J^-1 (Omega x J Omega) + A Omega + B U of the linear model (seed 000, eq. 7)."""
        return self.alloc.omega_dot(u_rad, est.rates_frd_rad_s)

    def body_force_accel_ned(self, est, rot, vel_frd, tm_n, u_rad) -> np.ndarray:
        """The seed-000 model has thrust along body z only: no neglected body forces."""
        return np.zeros(3)


def input_map_for(profile):
    """The law's actuator model: exact VARIO inversion on vario2010 airframes, else linear_model."""
    if profile.model == "vario2010":
        return VarioInputMap(Vario2010Params.from_profile(profile), profile.u_min_rad, profile.u_max_rad)
    return LinearInputMap(LinearAllocation.from_profile(profile))


class AFLCController:
    """AFLC of seed 002; ``_derivatives`` is the hook AADRC overrides with its ESO estimates."""

    def __init__(self, input_map, translation_poles, yaw_poles, name: str = "aflc",
                 rate_loop_tau_s=(0.04, 0.04, 0.08)):
        self.name = name
        self.imap = input_map
        self.m = float(input_map.mass_kg)
        self.g = float(input_map.g_m_s2)
        self.k_pos = poly_from_poles(translation_poles)  # k0..k3
        self.k_yaw = poly_from_poles(yaw_poles)  # c0, c1
        self.rate_tau = np.asarray(rate_loop_tau_s, dtype=float)
        self._k_pos, self._k_yaw, self._rate_tau = self.k_pos.tolist(), self.k_yaw.tolist(), self.rate_tau.tolist()
        self.tm_min, self.tm_max = input_map.thrust_range_n()
        self.reset()

    @classmethod
    def from_profile(cls, profile, name: str = "aflc") -> "AFLCController":
        s = profile.gains(name)
        return cls(input_map_for(profile), s.translation_poles_1_s, s.yaw_poles_1_s, name=name,
                   rate_loop_tau_s=s.rate_loop_tau_s)

    # -- controller interface --------------------------------------------------------------

    def reset(self) -> None:
        self.imap.reset()
        self.tm = -self.m * self.g  # the paper's initial TM = -m g (-73.5 N on the VARIO)
        self.tm_dot = 0.0
        self.tm_ddot = 0.0
        self._started = False
        self._u_prev = np.zeros(4)
        self._h = 0.02  # last control interval, s (the first step has none)
        self._tm_held = self.tm
        self._rate_ref: np.ndarray | None = None

    def feedback_applied(self, u_applied_rad) -> None:
        self._u_prev = np.asarray(u_applied_rad, dtype=float)
        self.imap.applied(self._u_prev)

    def observer_status(self) -> ObserverStatus:
        return ObserverStatus(names=(), d_hat=np.zeros(0), d_hat_dot=np.zeros(0))

    def set_rate_loop_tau(self, tau_s) -> None:
        """The first-order time constant (s, per axis) of the rate loop this law's setpoints drive:
        a wrapper that reshapes the loop (heliflight/control/rateloop.py) states the loop it leaves."""
        self.rate_tau = np.asarray(tau_s, dtype=float)
        self._rate_tau = self.rate_tau.tolist()

    # -- internals -----------------------------------------------------------------------

    def _rates_setpoint(self, rates_frd, omega_dot, h: float) -> np.ndarray:
        """Rates-output setpoint Omega_ref + tau Omega' (module docstring), Omega_ref advanced over h."""
        if self._rate_ref is None:
            self._rate_ref = list(rates_frd)
        band = RATE_REF_BAND_RAD_S
        self._rate_ref = [min(max(ref + h * od, om - band), om + band)
                          for ref, od, om in zip(self._rate_ref, omega_dot, rates_frd)]
        return np.array([ref + tau * od for ref, tau, od in zip(self._rate_ref, self._rate_tau, omega_dot)])

    def _advance_thrust(self, dt_s: float) -> None:
        """TM'' held over the last interval (exact double integration), then the anti-windup clamp."""
        self.tm += dt_s * self.tm_dot + 0.5 * dt_s * dt_s * self.tm_ddot
        self.tm_dot += dt_s * self.tm_ddot
        if self.tm < self.tm_min or self.tm > self.tm_max:
            self.tm = min(max(self.tm, self.tm_min), self.tm_max)
            self.tm_dot = 0.0

    def _model_outputs(self, est: StateEstimate, rot: np.ndarray):
        """Y, Y', Y'', Y''' (NED, 3 floats each) of the approximate model (9) and psi, psi'."""
        p, q, r = est.rates_frd_rad_s.tolist()
        tm, tmd, m = self.tm, self.tm_dot, self.m
        rows = rot.tolist()
        # Y'' = g e3 + r3 TM / m;  Y''' = (R (Omega x e3) TM + r3 TM') / m with Omega x e3 = (q, -p, 0)
        y2 = [rows[0][2] * tm / m, rows[1][2] * tm / m, self.g + rows[2][2] * tm / m]
        y3 = [((a * q + b * -p + c * 0.0) * tm + c * tmd) / m for a, b, c in rows]
        phi, th = float(est.euler_rad[0]), float(est.euler_rad[1])
        psi_dot = (math.sin(phi) * q + math.cos(phi) * r) / math.cos(th)
        return (est.pos_ned_m.tolist(), est.vel_ned_m_s.tolist(), y2, y3), (float(est.euler_rad[2]), psi_dot)

    def _derivatives(self, est, rot, vel_frd, dt_s):
        """(Y0..Y3, psi, psi', f_p (3,), f_psi) used by the law; AFLC: the model's, no compensation."""
        ys, (psi, psid) = self._model_outputs(est, rot)
        return ys, psi, psid, (0.0, 0.0, 0.0), 0.0

    def _after_law(self, v_p, v_psi: float) -> None:
        """Hook: the virtual inputs actually realised (AADRC feeds them to its ESOs); when an
        actuator saturates they are recomputed from the saturated inputs through the nominal model."""

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:
        """One step of the law (module docstring), in scalars where the vectors have 3 or 4 components."""
        rot = rotation_body_to_ned(*est.euler_rad.tolist())
        vel_frd = rot.T @ est.vel_ned_m_s
        if self._started:
            self._advance_thrust(dt_s)
        self.imap.advance(est, vel_frd, dt_s)
        (y0, y1, y2, y3), psi, psid, f_p, f_psi = self._derivatives(est, rot, vel_frd, dt_s if self._started else 0.0)
        self._started = True
        P0, P1, P2, P3, P4 = ref.pos_ned_m[:5].tolist()
        k0, k1, k2, k3 = self._k_pos
        v_p = [P4[i] - k3 * (y3[i] - P3[i]) - k2 * (y2[i] - P2[i]) - k1 * (y1[i] - P1[i]) - k0 * (y0[i] - P0[i]) - f_p[i]
               for i in range(3)]
        c0, c1 = self._k_yaw
        yr0, yr1, yr2 = ref.yaw_rad[:3].tolist()
        v_psi = yr2 - c1 * (psid - yr1) - c0 * wrap_pi(psi - yr0) - f_psi
        # decoupling (eq. 11): [xi'''', psi''] = A_e [TM'', p', q', r'] + b
        p, q, r = est.rates_frd_rad_s.tolist()
        phi, th = float(est.euler_rad[0]), float(est.euler_rad[1])
        sf, cf, ct, tt = math.sin(phi), math.cos(phi), math.cos(th), math.tan(th)
        tm, m, tmd = self.tm, self.m, self.tm_dot
        (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = rot.tolist()
        # b_p = (R (Omega x (Omega x e3)) TM + 2 R (Omega x e3) TM') / m, in scalars
        o0, o1, o2 = r * p, r * q, -(p * p + q * q)
        b_p = [((r11 * o0 + r12 * o1 + r13 * o2) * tm + 2.0 * (r11 * q - r12 * p) * tmd) / m,
               ((r21 * o0 + r22 * o1 + r23 * o2) * tm + 2.0 * (r21 * q - r22 * p) * tmd) / m,
               ((r31 * o0 + r32 * o1 + r33 * o2) * tm + 2.0 * (r31 * q - r32 * p) * tmd) / m]
        phid = p + sf * tt * q + cf * tt * r
        thd = cf * q - sf * r
        b_psi = phid * (cf * q - sf * r) / ct + thd * tt * psid
        # A_e w = rhs in closed form: the upper block is R diag-permuted (R orthonormal), row 4 is
        # triangular: w0 = m r3.e, w1 = -m/TM r2.e, w2 = m/TM r1.e (e = v_p - b_p), then r'
        e0, e1, e2 = v_p[0] - b_p[0], v_p[1] - b_p[1], v_p[2] - b_p[2]
        w2 = m * (r11 * e0 + r21 * e1 + r31 * e2) / tm
        self.tm_ddot = m * (r13 * e0 + r23 * e1 + r33 * e2)
        omega_dot = (-m * (r12 * e0 + r22 * e1 + r32 * e2) / tm, w2, (v_psi - b_psi - sf / ct * w2) * ct / cf)
        # Held inputs over the coming interval h (ZOH): realise the interval means of the model's
        # thrust ramp and of Omega' at the mid-interval rates (otherwise the sampled plant lags the
        # continuous chain by ~h/2, which the ESOs would read as a fast disturbance).
        if dt_s > 0.0:
            self._h = dt_s
        h = self._h
        tm_mean = self.tm + 0.5 * h * self.tm_dot + h * h * self.tm_ddot / 6.0
        tm_mean = min(max(tm_mean, self.tm_min), self.tm_max)
        est_mid = StateEstimate(est.t_s, est.pos_ned_m, est.vel_ned_m_s, est.euler_rad,
                                np.array([p + 0.5 * h * omega_dot[0], q + 0.5 * h * omega_dot[1],
                                          r + 0.5 * h * omega_dot[2]]))
        u_unsat, u = self.imap.inputs(tm_mean, omega_dot, est_mid, vel_frd)
        if not math.isfinite(math.fsum(u.tolist())):
            raise FloatingPointError(f"{self.name}: non-finite actuator command {u}")
        self.feedback_applied(u)
        self._tm_held = tm_mean
        sat = (u != u_unsat).tolist()
        if any(sat):  # anti-windup: the virtual input the saturated inputs realise
            a_e = np.zeros((4, 4))
            a_e[0:3, 0] = rot[:, 2] / m
            a_e[0:3, 1] = -tm * rot[:, 1] / m
            a_e[0:3, 2] = tm * rot[:, 0] / m
            a_e[3, 2] = sf / ct
            a_e[3, 3] = cf / ct
            w_real = np.concatenate(([self.tm_ddot], self.imap.omega_dot_for(u, est_mid, rot)))
            v_real = (a_e @ w_real + np.array([*b_p, b_psi])).tolist()
            self._after_law(v_real[0:3], v_real[3])
        else:
            self._after_law(v_p, v_psi)
        return ControlCommand(
            u_rad=u,
            u_unsat_rad=u_unsat,
            rates_sp_frd_rad_s=self._rates_setpoint([p, q, r], omega_dot, h),
            thrust_per_mass_m_s2=self.tm / m,
            saturated=tuple(sat),
        )
