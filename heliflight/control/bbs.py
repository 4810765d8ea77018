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

from heliflight.control import bbs_kernel as kernel
from heliflight.control.observers import GPIO, GPIOBank, NonlinearDO
from heliflight.models.wang2019 import Wang2019Params
from heliflight.types import DISTURBANCE_NAMES, ControlCommand, ObserverStatus, Reference, StateEstimate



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
        self._pack()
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
        self._d0: list[float] | None = None

    def set_initial_disturbance(self, d_hat) -> None:
        """Start the observers at these estimates (``DISTURBANCE_NAMES`` order) instead of zero, at
        the next initialisation: a take-over from a vehicle already flying (bumpless transfer)."""
        self._d0 = [float(v) for v in d_hat]

    def feedback_applied(self, u_applied_rad) -> None:
        """A lower layer (mixer, actuator limits) applied a different input: observers use it."""
        self._u_prev = [float(v) for v in u_applied_rad]
        if self._u_hist:
            self._u_hist[-1] = (self._u_hist[-1][0], self._u_prev)
        if self._x_prev is not None:
            self._h_prev = self._model_terms(self._x_prev, self._u_prev)

    def observer_status(self) -> ObserverStatus:
        if self._bank is not None:
            xe = np.append(self._bank.x, 0.0)
            return ObserverStatus(names=DISTURBANCE_NAMES, d_hat=xe[self._dhat_idx], d_hat_dot=xe[self._dhat_dot_idx])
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
        """Remark 8: xi_1 (and xi_2) from the measurement (or all zeros), estimates zero unless
        ``set_initial_disturbance`` gave them."""
        d0 = self._d0 if self._d0 is not None else [0.0] * len(DISTURBANCE_NAMES)
        self._d0 = None
        inits = []
        for k, d in zip(DISTURBANCE_NAMES, d0):
            ob = self.observers[k]
            if isinstance(ob, GPIO):
                if self.observer_init == "zero":
                    inits.append(None)
                elif ob.kind == 12:
                    inits.append([xs[_GPIO_MEAS[k]], xs[_GPIO_MEAS[k] + 3], d])
                else:
                    inits.append([xs[_GPIO_MEAS[k]], d])
            else:
                ob.reset([xs[_DO_MEAS[k]]], d_hat=d)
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

    def _pack(self) -> None:
        """The compiled law's constant vectors (heliflight.control.bbs_kernel)."""
        pr, G = self.params, self.gains
        self._prm = np.array([pr.g_m_s2, pr.z_w_1_s, pr.z_col_m_rad_s2, *pr.inertia_kg_m2,
                              *(v for row in self._a for v in row), *(v for row in self._b for v in row),
                              *self._b1inv[0], *self._b1inv[1]], dtype=float)
        self._gain_vec = np.array([G.k_z, G.k_w, G.k_psi, G.k_r, *G.k_p1, *G.k_v1, *G.k_r1, *G.k_omega1], dtype=float)
        self._umin = np.array(self.u_min, dtype=float)
        self._umax = np.array(self.u_max, dtype=float)
        self._out = np.zeros(kernel.N_OUT)
        # load the compiled law now (hover, no error), not in the first control cycle
        kernel.law(np.zeros(12), np.zeros((5, 3)), np.zeros(5), np.zeros(12), self._prm, self._gain_vec,
                   self._umin, self._umax, self._out)
        # dh = [d1, d1', d1'', d3, d3', d3'', d4, d4', d4'', d2, d5, d6] gathered from the observer states
        if self._bank is not None:
            idx = []
            for name, ks in (("d1", 3), ("d3", 3), ("d4", 3), ("d2", 1), ("d5", 1), ("d6", 1)):
                ob, s0 = self.observers[name], int(self._bank._starts[DISTURBANCE_NAMES.index(name)])
                idx += [s0 + ob.d_index + k if ob.d_index + k < ob.n else -1 for k in range(ks)]
            self._dh_idx = np.array(idx)
            first = [int(s0) + ob.d_index for s0, ob in zip(self._bank._starts, self._bank.observers)]
            self._dhat_idx = np.array(first)
            self._dhat_dot_idx = np.array([i + 1 if ob.d_index + 1 < ob.n else -1
                                           for i, ob in zip(first, self._bank.observers)])

    def _disturbance_vector(self) -> np.ndarray:
        if self._bank is not None:
            return np.append(self._bank.x, 0.0)[self._dh_idx]  # index -1: beyond the order, 0
        ob = self.observers
        return np.array([ob["d1"].d, 0.0, 0.0, ob["d3"].d, 0.0, 0.0, ob["d4"].d, 0.0, 0.0,
                         ob["d2"].d, ob["d5"].d, ob["d6"].d])

    def _law(self, xs: list[float], ref: Reference) -> ControlCommand:
        o = self._out
        kernel.law(np.array(xs), ref.pos_ned_m, ref.yaw_rad, self._disturbance_vector(), self._prm,
                   self._gain_vec, self._umin, self._umax, o)
        vals = o.tolist()
        self._h_next = vals[16:22]
        # virtual controls and their analytic derivatives, for diagnostics and derivative tests
        self.internals = (tuple(vals[22:24]), tuple(vals[24:26]), tuple(vals[26:28]), tuple(vals[28:30]))
        return ControlCommand(
            u_rad=o[0:4].copy(),
            u_unsat_rad=o[4:8].copy(),
            rates_sp_frd_rad_s=o[8:11].copy(),
            thrust_per_mass_m_s2=vals[11],
            saturated=(vals[12] != 0.0, vals[13] != 0.0, vals[14] != 0.0, vals[15] != 0.0),
        )
