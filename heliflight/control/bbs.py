"""Composite block-backstepping law of seed 000 (Wang, Yu, Li, Liu 2019), with GPIO or DO estimates.

Laws: altitude (22), yaw (26)-(27), horizontal blocks (30), (33), (36). Errors are desired minus
actual. NED/FRD frame as the paper (gravity +g e3, thrust Tm = -g + Zw w + Zcol dcol < 0 is up).

Derivatives (not in the paper, computed analytically here; see tests/test_bbs_derivatives.py):
- R1*' and Omega1*' by the chain rule from the nominal model (state derivatives from eq. (7) with
  the disturbance estimates in place of the disturbances), the GPIO derivative states
  (d_hat^(k) = xi_(3+k) of (12)) and the trajectory's analytic derivatives up to 4th order.
- Tm'' contains r33'', which depends on p', q' and therefore on U1 itself; instead of delaying it we
  solve that (rank-one, 2x2) linear equation exactly: Omega1' = b + m (g^T Omega1').
- Named approximation: the derivatives of the disturbance estimates are the GPIO's derivative
  states, not the time derivative of the estimate itself (they differ by the innovation term, which
  vanishes as the observer converges). BBS+DO uses zero for them, as the paper states.
- When dcol saturates, Tm' = Zw w' and Tm'' = Zw w'' (dcol held).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.control.observers import GPIO, GPIOBank, NonlinearDO
from heliflight.models.wang2019 import Wang2019Params
from heliflight.profile import Arr, Map, MapOf, Num, Str, Vec, register_controller_schema
from heliflight.types import DISTURBANCE_NAMES, ControlCommand, ObserverStatus, Reference, StateEstimate

_GAINS = {
    "k_z": Num(0.0, 1e3),
    "k_w": Num(0.0, 1e3),
    "k_psi": Num(0.0, 1e3),
    "k_r": Num(0.0, 1e3),
    "k_p1": Arr((2,), 0.0, 1e3),
    "k_v1": Arr((2,), 0.0, 1e3),
    "k_r1": Arr((2,), 0.0, 1e3),
    "k_omega1": Arr((2,), 0.0, 1e3),
}
register_controller_schema(
    "bbs-gpio",
    Map(
        {
            **_GAINS,
            "gpio_gains": MapOf(Vec(0.0, 1e6, 2, 12), keys=DISTURBANCE_NAMES),
            "observer_init": Str(("measured", "zero"), required=False, default="measured"),
        }
    ),
)
register_controller_schema("bbs-do", Map({**_GAINS, "do_lambda": Arr((6,), 1e-3, 1e3)}))


@dataclass(frozen=True)
class BBSGains:
    k_z: float
    k_w: float
    k_psi: float
    k_r: float
    k_p1: tuple[float, float]
    k_v1: tuple[float, float]
    k_r1: tuple[float, float]
    k_omega1: tuple[float, float]

    @classmethod
    def from_section(cls, s) -> "BBSGains":
        return cls(
            s.k_z, s.k_w, s.k_psi, s.k_r,
            *(tuple(float(v) for v in s[k]) for k in ("k_p1", "k_v1", "k_r1", "k_omega1")),
        )


# observer channel of each disturbance: (GPIO kind, index of the measured state in x)
#   d1 = dw (z; w), d2 = dr (r), d3 = du (x; u), d4 = dv (y; v), d5 = dp (p), d6 = dq (q)
_GPIO_KIND = {"d1": 12, "d2": 14, "d3": 12, "d4": 12, "d5": 14, "d6": 14}
_GPIO_MEAS = {"d1": 2, "d2": 11, "d3": 0, "d4": 1, "d5": 9, "d6": 10}
_DO_MEAS = {"d1": 5, "d2": 11, "d3": 3, "d4": 4, "d5": 9, "d6": 10}


class BBSController:
    """Composite BBS law; ``estimator`` is "gpio" (BBS+GPIO, the paper's) or "do" (BBS+DOs)."""

    def __init__(
        self,
        params: Wang2019Params,
        gains: BBSGains,
        estimator: str,
        observer_gains,
        u_min_rad,
        u_max_rad,
        observer_init: str = "measured",
        name: str | None = None,
        measurement_delay_s: float = 0.0,
    ):
        self.params = params
        self.gains = gains
        self.estimator = estimator
        self.name = name or f"bbs-{estimator}"
        self.u_min = [float(v) for v in u_min_rad]
        self.u_max = [float(v) for v in u_max_rad]
        self.observer_init = observer_init
        a = params.a_1_s
        b = params.b_1_s2
        if any(abs(b[i][3]) > 0 for i in (0, 1)):
            raise ValueError("BBS law needs B[0:2, 3] = 0 (pedal must not drive roll/pitch), seed 000 eq. (6)")
        self._b1 = ((b[0][1], b[0][2]), (b[1][1], b[1][2]))
        det = self._b1[0][0] * self._b1[1][1] - self._b1[0][1] * self._b1[1][0]
        if abs(det) < 1e-9:
            raise ValueError("B1 (cyclic to roll/pitch acceleration) is singular")
        self._b1inv = (
            (self._b1[1][1] / det, -self._b1[0][1] / det),
            (-self._b1[1][0] / det, self._b1[0][0] / det),
        )
        self._bank = None
        if estimator == "gpio":
            self.observers = {k: GPIO(_GPIO_KIND[k], observer_gains[k], name=k) for k in DISTURBANCE_NAMES}
            self._bank = GPIOBank([self.observers[k] for k in DISTURBANCE_NAMES])
        elif estimator == "do":
            self.observers = {k: NonlinearDO(lam, name=k) for k, lam in zip(DISTURBANCE_NAMES, observer_gains)}
        else:
            raise ValueError("estimator must be 'gpio' or 'do'")
        self._a = a
        self._b = b
        self.measurement_delay_s = float(measurement_delay_s)
        self.reset()

    @classmethod
    def from_profile(cls, profile, name: str) -> "BBSController":
        s = profile.gains(name)
        params = Wang2019Params.from_profile(profile)
        if name == "bbs-gpio":
            return cls(params, BBSGains.from_section(s), "gpio", s.gpio_gains, profile.u_min_rad,
                       profile.u_max_rad, observer_init=s.observer_init, name=name)
        return cls(params, BBSGains.from_section(s), "do", s.do_lambda, profile.u_min_rad,
                   profile.u_max_rad, name=name)

    # -- controller interface --------------------------------------------------------------

    def set_measurement_delay(self, delay_s: float) -> None:
        """Known age of the state estimate (telemetry latency). The observers then pair each
        measurement with the input that acted at the measured instant, not the newest one:
        otherwise the input-to-measurement lag reads as a fast disturbance that the composite
        term feeds back (a roll oscillation at ~1 Hz with 20 ms latency and servo lag)."""
        if not (0.0 <= delay_s < 1.0):
            raise ValueError(f"measurement delay must be in [0, 1) s, got {delay_s}")
        self.measurement_delay_s = float(delay_s)

    def reset(self) -> None:
        """Forget all history; the next update initialises the observers from its measurement."""
        self._u_hist: list[tuple[float, list[float]]] = []  # (t_s, applied input) of recent steps
        self.internals: tuple = ()
        """(R1*, R1*', Omega1*, Omega1*') of the last update (seed 000 eqs. 30, 33), for diagnostics."""
        self._x_prev: list[float] | None = None
        self._u_prev: list[float] = [0.0, 0.0, 0.0, 0.0]

    def feedback_applied(self, u_applied_rad) -> None:
        """A lower layer (mixer, actuator limits) applied a different input: observers use it."""
        self._u_prev = [float(v) for v in u_applied_rad]
        if self._u_hist:
            self._u_hist[-1] = (self._u_hist[-1][0], self._u_prev)
        if self._x_prev is not None:
            self._h_prev = self._model_terms(self._x_prev, self._u_prev)

    def observer_status(self) -> ObserverStatus:
        obs = self.observers
        return ObserverStatus(
            names=DISTURBANCE_NAMES,
            d_hat=np.array([obs[k].d_hat for k in DISTURBANCE_NAMES]),
            d_hat_dot=np.array([obs[k].d_hat_derivative(1) for k in DISTURBANCE_NAMES]),
        )

    # -- internals -----------------------------------------------------------------------

    @staticmethod
    def _state_list(est: StateEstimate) -> list[float]:
        return [*est.pos_ned_m.tolist(), *est.vel_ned_m_s.tolist(), *est.euler_rad.tolist(), *est.rates_frd_rad_s.tolist()]

    def _init_observers(self, xs: list[float]) -> None:
        """Remark 8: xi_1 (and xi_2) from the measurement (or all zeros), estimates zero."""
        inits = []
        for k in DISTURBANCE_NAMES:
            ob = self.observers[k]
            if isinstance(ob, GPIO):
                if self.observer_init == "zero":
                    inits.append(None)
                elif ob.kind == 12:
                    inits.append([xs[_GPIO_MEAS[k]], xs[_GPIO_MEAS[k] + 3]])
                else:
                    inits.append([xs[_GPIO_MEAS[k]]])
            else:
                ob.reset([xs[_DO_MEAS[k]]])
        if self._bank is not None:
            self._bank.reset(inits)

    def _model_terms(self, xs: list[float], u: list[float]) -> list[float]:
        """Known model terms h_i of the observer channels (seed 000, after (12) and (14))."""
        pr = self.params
        g = pr.g_m_s2
        jx, jy, jz = pr.inertia_kg_m2
        a, b = self._a, self._b
        phi, th, psi = xs[6], xs[7], xs[8]
        p, q, r = xs[9], xs[10], xs[11]
        sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        sp, cp = math.sin(psi), math.cos(psi)
        tm = -g + pr.z_w_1_s * xs[5] + pr.z_col_m_rad_s2 * u[0]
        om = (p, q, r)
        rows = [sum(a[i][j] * om[j] for j in range(3)) + sum(b[i][j] * u[j] for j in range(4)) for i in range(3)]
        return [
            g + cf * ct * tm,  # h1 (d1)
            (jx - jy) / jz * p * q + rows[2],  # h2 (d2)
            (cf * st * cp + sf * sp) * tm,  # h3 (d3)
            (cf * st * sp - sf * cp) * tm,  # h4 (d4)
            (jy - jz) / jx * q * r + rows[0],  # h5 (d5)
            (jz - jx) / jy * p * r + rows[1],  # h6 (d6)
        ]

    def _update_observers(self, xs: list[float], dt_s: float) -> None:
        if self._x_prev is None:
            self._init_observers(xs)
            return
        h = self._h_prev
        if self._bank is not None:
            self._bank.update([xs[_GPIO_MEAS[k]] for k in DISTURBANCE_NAMES], h, dt_s)
        else:
            for i, k in enumerate(DISTURBANCE_NAMES):
                self.observers[k].update(xs[_DO_MEAS[k]], h[i], dt_s)

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:
        """One control step; ``dt_s`` is the time since the previous call (ignored on the first)."""
        xs = self._state_list(est)
        if self.measurement_delay_s > 0.0 and self._x_prev is not None:
            self._h_prev = self._model_terms(self._x_prev, self._input_at(est.t_s - dt_s - self.measurement_delay_s))
        self._update_observers(xs, dt_s)
        cmd = self._law(xs, ref)
        self._x_prev = xs
        self._u_prev = cmd.u_rad.tolist()
        self._h_prev = self._h_next
        if self.measurement_delay_s > 0.0:
            self._u_hist.append((est.t_s, self._u_prev))
            while len(self._u_hist) > 2 and self._u_hist[1][0] <= est.t_s - self.measurement_delay_s - 0.5:
                self._u_hist.pop(0)
        return cmd

    def _input_at(self, t_s: float) -> list[float]:
        """The applied input that was acting at time t_s (zero-order hold; before history: trim)."""
        u = [0.0, 0.0, 0.0, 0.0]
        for t_k, u_k in self._u_hist:
            if t_k <= t_s + 1e-9:
                u = u_k
            else:
                break
        return u

    def _law(self, xs: list[float], ref: Reference) -> ControlCommand:  # noqa: C901 (one equation chain)
        pr, G = self.params, self.gains
        g, zw, zcol = pr.g_m_s2, pr.z_w_1_s, pr.z_col_m_rad_s2
        jx, jy, jz = pr.inertia_kg_m2
        A, B = self._a, self._b
        x, y, z, u, v, w, phi, th, psi, p, q, r = xs
        P = ref.pos_ned_m.tolist()
        xr = [P[k][0] for k in range(5)]
        yr = [P[k][1] for k in range(5)]
        zr = [P[k][2] for k in range(5)]
        psr = ref.yaw_rad.tolist()
        ob = self.observers
        d1, d1d, d1dd = (ob["d1"].d_hat_derivative(k) for k in range(3))
        d3, d3d, d3dd = (ob["d3"].d_hat_derivative(k) for k in range(3))
        d4, d4d, d4dd = (ob["d4"].d_hat_derivative(k) for k in range(3))
        d2, d5, d6 = ob["d2"].d_hat, ob["d5"].d_hat, ob["d6"].d_hat
        umin, umax = self.u_min, self.u_max

        sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        sp, cp = math.sin(psi), math.cos(psi)
        r11, r12, r13 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
        r21, r22, r23 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
        r31, r32, r33 = -st, sf * ct, cf * ct
        # R' = R S(Omega) (seed 000, after eq. 7)
        r11d, r12d, r13d = r12 * r - r13 * q, -r11 * r + r13 * p, r11 * q - r12 * p
        r21d, r22d, r23d = r22 * r - r23 * q, -r21 * r + r23 * p, r21 * q - r22 * p
        r31d, r32d, r33d = r32 * r - r33 * q, -r31 * r + r33 * p, r31 * q - r32 * p

        # ---- altitude, eq. (22) ----
        ez, ew = zr[0] - z, zr[1] - w
        Q = zr[2] - g - d1 + G.k_z * ez + G.k_w * ew
        dcol_u = Q / (zcol * r33) + (g - zw * w) / zcol
        dcol = min(max(dcol_u, umin[0]), umax[0])
        col_free = dcol == dcol_u
        tm = -g + zw * w + zcol * dcol
        wd = g + r33 * tm + d1
        ewd = zr[2] - wd
        if col_free:  # Tm = Q / r33
            Qd = zr[3] - d1d + G.k_z * ew + G.k_w * ewd
            tmd = (Qd - tm * r33d) / r33
        else:
            tmd = zw * wd
        wdd = r33d * tm + r33 * tmd + d1d
        ewdd = zr[3] - wdd
        r33dd0 = r31d * q - r32d * p  # r33'' = r33dd0 + (r31 q' - r32 p')
        if col_free:
            Qdd = zr[4] - d1dd + G.k_z * ewd + G.k_w * ewdd
            tmdd0 = (Qdd - 2.0 * tmd * r33d - tm * r33dd0) / r33
            c_tm = -tm / r33  # Tm'' = tmdd0 + c_tm (r31 q' - r32 p')
        else:
            tmdd0, c_tm = zw * wdd, 0.0

        # ---- horizontal, eqs. (30), (33), (36) ----
        kp, kv, kR, kO = G.k_p1, G.k_v1, G.k_r1, G.k_omega1
        eP = (xr[0] - x, yr[0] - y)
        eV = (xr[1] - u, yr[1] - v)
        dV = (d3, d4)
        dVd = (d3d, d4d)
        dVdd = (d3dd, d4dd)
        R1 = (r13, r23)
        R1d = (r13d, r23d)
        refs = (xr, yr)
        Rs, Rsd, eR, eRd, S, Sd0, cS = [], [], [], [], [], [], []
        for i in range(2):
            ref_i = refs[i]
            v1d = R1[i] * tm + dV[i]  # model V1'
            eVd = ref_i[2] - v1d
            N = ref_i[2] - dV[i] + kv[i] * eV[i] + kp[i] * eP[i]
            Nd = ref_i[3] - dVd[i] + kv[i] * eVd + kp[i] * eV[i]
            rs = N / tm
            rsd = (Nd - rs * tmd) / tm
            v1dd = R1d[i] * tm + R1[i] * tmd + dVd[i]
            eVdd = ref_i[3] - v1dd
            Ndd = ref_i[4] - dVdd[i] + kv[i] * eVdd + kp[i] * eVd
            rsdd0 = (Ndd - 2.0 * rsd * tmd - rs * tmdd0) / tm
            crs = -rs * c_tm / tm  # R1*'' = rsdd0 + crs (r31 q' - r32 p')
            er = rs - R1[i]
            erd = rsd - R1d[i]
            Rs.append(rs)
            Rsd.append(rsd)
            eR.append(er)
            eRd.append(erd)
            S.append(rsd + kR[i] * er + (eV[i] + eP[i]) * tm / 5.0)
            Sd0.append(rsdd0 + kR[i] * erd + (eVd + eV[i]) * tm / 5.0 + (eV[i] + eP[i]) * tmd / 5.0)
            cS.append(crs)
        # H1 = [[-r12, r11], [-r22, r21]], det H1 = r33
        det = -r12 * r21 + r11 * r22
        h_inv = ((r21 / det, -r11 / det), (r22 / det, -r12 / det))
        oms = (h_inv[0][0] * S[0] + h_inv[0][1] * S[1], h_inv[1][0] * S[0] + h_inv[1][1] * S[1])
        # H1' Omega1*
        hdo = (-r12d * oms[0] + r11d * oms[1], -r22d * oms[0] + r21d * oms[1])
        t0, t1 = Sd0[0] - hdo[0], Sd0[1] - hdo[1]
        a_vec = (h_inv[0][0] * t0 + h_inv[0][1] * t1, h_inv[1][0] * t0 + h_inv[1][1] * t1)
        m_vec = (h_inv[0][0] * cS[0] + h_inv[0][1] * cS[1], h_inv[1][0] * cS[0] + h_inv[1][1] * cS[1])
        eO = (oms[0] - p, oms[1] - q)
        # (36): desired Omega1' = Omega1*' + kOmega eOmega + H1^T eR1
        b_vec = (
            a_vec[0] + kO[0] * eO[0] + (-r12 * eR[0] - r22 * eR[1]),
            a_vec[1] + kO[1] * eO[1] + (r11 * eR[0] + r21 * eR[1]),
        )
        # Omega1' = b + m s with s = r31 q' - r32 p' (exact solve of the U1 self-dependence)
        gb = -r32 * b_vec[0] + r31 * b_vec[1]
        gm = -r32 * m_vec[0] + r31 * m_vec[1]
        s_impl = gb / (1.0 - gm)
        omd = (b_vec[0] + m_vec[0] * s_impl, b_vec[1] + m_vec[1] * s_impl)
        f1 = ((jy - jz) / jx * q * r, (jz - jx) / jy * p * r)
        rhs = [
            omd[i] - f1[i] - (A[i][0] * p + A[i][1] * q + A[i][2] * r) - B[i][0] * dcol - (d5, d6)[i]
            for i in range(2)
        ]
        bi = self._b1inv
        dlon_u = bi[0][0] * rhs[0] + bi[0][1] * rhs[1]
        dlat_u = bi[1][0] * rhs[0] + bi[1][1] * rhs[1]
        dlon = min(max(dlon_u, umin[1]), umax[1])
        dlat = min(max(dlat_u, umin[2]), umax[2])

        # ---- yaw, eqs. (26)-(27) ----
        tt = st / ct
        phid = p + sf * tt * q + cf * tt * r
        thd = cf * q - sf * r
        psid = (sf * q + cf * r) / ct
        eps = (psr[0] - psi + math.pi) % (2.0 * math.pi) - math.pi
        epsd = psr[1] - psid
        ka, kb = ct / cf, sf / cf
        kad = (-st * thd * cf + ct * sf * phid) / (cf * cf)
        kbd = phid / (cf * cf)
        # q' from the model with the applied cyclic
        qd = f1[1] + A[1][0] * p + A[1][1] * q + A[1][2] * r + B[1][0] * dcol + B[1][1] * dlon + B[1][2] * dlat + d6
        base = psr[1] + G.k_psi * eps
        r_star = ka * base - kb * q
        r_star_d = kad * base + ka * (psr[2] + G.k_psi * epsd) - kbd * q - kb * qd
        e_r = r_star - r
        nr_terms = A[2][0] * p + A[2][1] * q + A[2][2] * r + B[2][0] * dcol + B[2][1] * dlon + B[2][2] * dlat
        dped_u = (r_star_d + (jy - jx) / jz * p * q - nr_terms - d2 + (cf / ct) * eps + G.k_r * e_r) / B[2][3]
        dped = min(max(dped_u, umin[3]), umax[3])

        # known model terms h_i with the applied input, for the next observer prediction
        pd_model = f1[0] + A[0][0] * p + A[0][1] * q + A[0][2] * r + B[0][0] * dcol + B[0][1] * dlon + B[0][2] * dlat
        qd_model = qd - d6
        rd_model = (jx - jy) / jz * p * q + nr_terms + B[2][3] * dped
        self._h_next = [g + r33 * tm, rd_model, r13 * tm, r23 * tm, pd_model, qd_model]
        # virtual controls and their analytic derivatives, for diagnostics and derivative tests
        self.internals = (tuple(Rs), tuple(Rsd), oms, (a_vec[0] + m_vec[0] * s_impl, a_vec[1] + m_vec[1] * s_impl))
        u_cmd = np.array([dcol, dlon, dlat, dped])
        return ControlCommand(
            u_rad=u_cmd,
            u_unsat_rad=np.array([dcol_u, dlon_u, dlat_u, dped_u]),
            rates_sp_frd_rad_s=np.array([oms[0], oms[1], r_star]),
            thrust_per_mass_m_s2=tm,
            saturated=(not col_free, dlon != dlon_u, dlat != dlat_u, dped != dped_u),
        )
