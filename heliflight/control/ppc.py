"""Prescribed-performance adaptive RBF-neural backstepping with nonlinear DOs under input saturation.

Seed 003 (T-REX 250, "prescribed performance-based adaptive neural network control ... subject to
input saturations and output constraints"). The paper's equations did not survive extraction; what
survived is the structure (5 steps, eqs. 17-66, see ../shared/REFERENCE.md). This module is a
RECONSTRUCTION of that structure from the literature the paper cites:

- Prescribed performance (Bechlioulis & Rovithakis, IEEE TAC 53(9) 2008 and Automatica 45(2)
  2009; the paper's refs 46-47): rho_i(t) = (rho0_i - rho_inf_i) e^(-l t) + rho_inf_i (paper eq. 17),
  e_i = rho_i S(w_i) with S = tanh, i.e. w_i = atanh(xi_i), xi_i = e_i / rho_i (eqs. 18-19). Then
  w' = M (e' - rho' xi) with M = diag(1 / (rho_i (1 - xi_i^2))) (the paper's M_P; our N_P = -rho' xi).
  Virtual velocity (paper eq. 21, low-complexity form of Bechlioulis-Rovithakis):
      V_d = Pd' + rho' xi - K_P rho_inf w       so that  w' = M (-K_P rho_inf w + dV).
  While w stays bounded, |e_i(t)| < rho_i(t): the envelope holds at all times.
- Thrust vector (Step 2, eqs. 25-31; NED, specific thrust Tm < 0 along body z, V' = g e3 + gamma Tm
  + DeltaF/m + d_f): desired specific force
      a_d = V_d' - K_V dV - c_P M w - g e3 - W_V^T S(V) - d_V_hat,
  magnitude from its vertical part with the current gamma_3 (the paper's delta_gamma_3 = 0):
  Tm = a_d3 / gamma_3, direction gamma_d12 = a_d12 / Tm. V_d' is computed analytically.
- RBF networks (paper eqs. 7-10, 26, 62; Gaussian basis s_j = exp(-|x - c_j|^2 / b^2) with
  centres on the diagonal of [-span, span]^q, as in the Chen/Ge line of work) approximate the
  force uncertainty DeltaF/m from V and the moment uncertainty DeltaM from Omega, with
  sigma-modification updates (paper eqs. 32, 65): W' = Gamma (S(x) delta^T - sigma W).
- Nonlinear disturbance observers (W.-H. Chen, IEEE/ASME TMech 9(4) 2004; Chen, Ge & Ren,
  Automatica 47(3) 2011 for saturated inputs; paper eqs. 33, 66): d_hat = z + lambda x,
  z' = -lambda z - lambda (lambda x + h(x, u)). The paper feeds the *unsaturated* command v to h, so
  its estimate is vartheta = (saturation error) + (disturbance). Here the law saturates its own
  inputs, so the saturation error Delta = B (U_sat - U_cmd) (and Zcol (dcol_sat - dcol_cmd)) is
  known exactly and fed to the observers (h uses the applied input). They then estimate the
  disturbance alone; the saturation error itself is not compensated, because compensating it makes
  the command wind up (v - vartheta_hat chases the limit). Discretised as a first-order filter of the
  model residual with pole exp(-lambda dt) (like heliflight.control.observers.NonlinearDO).
- Attitude (Step 3, eqs. 41-47): zeta = [gamma_1, gamma_2] = [r13, r23], zeta' = Z(Theta) [p, q] with
  Z = [[-r12, r11], [-r22, r21]] (det Z = r33 != 0 under Assumption 3);
      [p_d, q_d] = Z^-1 (zeta_d' - K_zeta d_zeta - Tm dV_12 / c_zeta).
- Yaw (Step 4, eqs. 50-56): prescribed performance on e_psi as in Step 1; r_d from
  psi' = (sin phi q + cos phi r) / cos theta.
- Rates (Step 5, eqs. 59-66): alpha = Omega_d' - K_Omega dOmega - [c_zeta Z^T d_zeta;
  c_psi M_psi (cos phi / cos theta) w_psi] - W_O^T S(Omega) - d_O_hat.
Lyapunov weights (our choice, for consistent units): V1 = sum c_P,i w_i^2 / 2 with
c_P,i = rho_inf,i^2 (1/s^2), V3 = c_zeta |d_zeta|^2 / 2 with c_zeta = c_zeta_g g (default g),
c_psi = rho_inf_psi^2.

Not in the paper (named, stated):
- Virtual-control derivatives zeta_d' and Omega_d' come from second-order critically damped command
  filters (dynamic-surface / command-filtered backstepping, Farrell et al., IEEE TAC 54(6) 2009),
  discretised exactly; errors are taken to the unfiltered virtual controls.
- Sampled-data realisation: the angular-acceleration demand alpha is meant as the average over the
  zero-order-hold period of the profile's linear rate model Omega' = A Omega + B U + ..., so the
  request passed to the allocation is phi1(A dt)^-1 alpha (phi1(M) = sum M^k / (k+1)!; -> alpha as
  dt -> 0). The rate observer uses the same exact discretisation.
- Thrust, tilt and rate commands are bounded (Tm <= -tm_min_g g; |zeta_d| <= sin(max_tilt_rad);
  |p_d|, |q_d|, |r_d| <= max_rate_rad_s, the magnitude limit of command-filtered backstepping), and if the initial
  error is outside 0.9 rho0 the law widens rho0 for that axis (``envelope_m`` reports the envelope
  actually prescribed; its time origin is the first update).
Inputs are produced through heliflight.control.allocation (the profile's linear_model) and
saturated at the profile limits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from scipy.linalg import expm

from heliflight.control.allocation import LinearAllocation
from heliflight.models.wang2019 import Wang2019Params
from heliflight.types import DISTURBANCE_NAMES, ControlCommand, ObserverStatus, Reference, StateEstimate


_XI_MAX = 0.995  # |e/rho| is clamped here (atanh = 3.0) if the envelope is ever left


@dataclass(frozen=True)
class PerformanceFunction:
    """rho(t) = (rho0 - rho_inf) e^(-l t) + rho_inf per axis (seed 003 eq. 17; Bechlioulis-Rovithakis)."""

    rho0: tuple[float, ...]
    rho_inf: tuple[float, ...]
    decay_1_s: float

    def __post_init__(self):
        object.__setattr__(self, "rho0", tuple(float(v) for v in self.rho0))
        object.__setattr__(self, "rho_inf", tuple(float(v) for v in self.rho_inf))

    def derivs(self, t_s: float) -> tuple[list[float], list[float], list[float]]:
        """(rho, rho', rho'') per axis at time ``t_s`` since the start of the manoeuvre."""
        lam = self.decay_1_s
        e = math.exp(-lam * max(t_s, 0.0))
        a = [(r0 - ri) * e for r0, ri in zip(self.rho0, self.rho_inf)]
        return [ai + ri for ai, ri in zip(a, self.rho_inf)], [-lam * ai for ai in a], [lam**2 * ai for ai in a]


@njit(cache=True)
def _rbf_basis(centres, inv_b2, x):
    """Gaussian basis s_j = exp(-|x - c_j|^2 / b^2) (compiled)."""
    n, m = centres.shape
    s = np.empty(n)
    for j in range(n):
        acc = 0.0
        for i in range(m):
            d = centres[j, i] - x[i]
            acc += d * d
        s[j] = math.exp(-acc * inv_b2)
    return s


@njit(cache=True)
def _rbf_adapt(w, s, err, k, sigma):
    """W += k (S err^T - sigma W) in place, k = dt Gamma (compiled)."""
    for j in range(w.shape[0]):
        for i in range(w.shape[1]):
            w[j, i] += k * (s[j] * err[i] - sigma * w[j, i])


class RBFNetwork:
    """Linearly parameterised Gaussian RBF approximator y = W^T S(x) with sigma-modification."""

    def __init__(self, n_in: int, n_out: int, nodes: int, span: float, width: float, gamma: float, sigma: float):
        self.centres = np.outer(np.linspace(-span, span, nodes), np.ones(n_in))
        self.inv_b2 = 1.0 / width**2
        self.gamma, self.sigma = gamma, sigma
        self.w = np.zeros((nodes, n_out))
        _rbf_adapt(np.zeros((nodes, n_out)), _rbf_basis(self.centres, self.inv_b2, np.zeros(n_in)), np.zeros(n_out),
                   0.0, sigma)  # load the compiled code now, not in the first control cycle

    def basis(self, x) -> np.ndarray:
        return _rbf_basis(self.centres, self.inv_b2, np.asarray(x, dtype=float))

    def __call__(self, x) -> np.ndarray:
        return self.basis(x) @ self.w

    def update(self, x, err, dt_s: float) -> None:
        """W' = Gamma (S(x) err^T - sigma W) (seed 003 eqs. 32/65), explicit Euler over dt."""
        self.adapt(self.basis(x), err, dt_s)

    def adapt(self, s: np.ndarray, err, dt_s: float) -> None:
        """``update`` with the basis S(x) already evaluated."""
        _rbf_adapt(self.w, s, np.asarray(err, dtype=float), dt_s * self.gamma, self.sigma)


@lru_cache(maxsize=64)
def _filter_design(omega: float, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation of y'' = w^2 (u - y) - 2 w y' (critically damped) with the input
    interpolated linearly between samples (first-order hold): (Phi, Gamma_u0, Gamma_slope)."""
    m = np.zeros((4, 4))
    m[0, 1] = 1.0
    m[1, 0], m[1, 1], m[1, 2] = -omega**2, -2.0 * omega, omega**2
    m[2, 3] = 1.0
    e = expm(m * dt_s)
    return e[:2, :2].copy(), e[:2, 2].copy(), e[:2, 3].copy()


class CommandFilter:
    """Second-order command filter giving a virtual control's derivative (Farrell et al. 2009).

    Driven by the linear interpolation of the sampled virtual control, so a ramp is differentiated
    exactly in steady state (a zero-order hold would add half a sample of lag). Python floats
    (2- and 3-vectors: numpy's per-call cost exceeds the arithmetic)."""

    def __init__(self, n: int, omega_rad_s: float):
        self.omega = float(omega_rad_s)
        self._dt: float | None = None
        self.reset([0.0] * n)

    def reset(self, u) -> None:
        self.y = [float(v) for v in u]
        self.yd = [0.0] * len(self.y)
        self.u_prev = list(self.y)

    def update(self, u, dt_s: float) -> list[float]:
        """Advance to the new sample ``u`` over dt; returns the derivative estimate."""
        if dt_s != self._dt:
            phi, g0, g1 = _filter_design(self.omega, round(dt_s, 9))
            self._dt, self._design = dt_s, (*phi.ravel().tolist(), *g0.tolist(), *g1.tolist())
        p00, p01, p10, p11, a0, a1, b0, b1 = self._design
        u = [float(v) for v in u]
        slope = [(a - b) / dt_s for a, b in zip(u, self.u_prev)]
        y = [p00 * y + p01 * yd + a0 * up + b0 * sl for y, yd, up, sl in zip(self.y, self.yd, self.u_prev, slope)]
        self.yd = [p10 * y + p11 * yd + a1 * up + b1 * sl for y, yd, up, sl in zip(self.y, self.yd, self.u_prev, slope)]
        self.y = y
        self.u_prev = u
        return self.yd


@lru_cache(maxsize=64)
def _zoh_rate_model(a_key: tuple, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi = e^(A dt), phi1(A dt)^-1) of the linear rate model; phi1 from the augmented exponential."""
    a = np.array(a_key)
    m = np.zeros((6, 6))
    m[:3, :3] = a * dt_s
    m[:3, 3:] = np.eye(3)
    e = expm(m)
    return e[:3, :3].copy(), np.linalg.inv(e[:3, 3:])


@dataclass(frozen=True)
class PPCGains:
    rho_pos: PerformanceFunction
    rho_yaw: PerformanceFunction
    k_p: tuple[float, float, float]
    k_v: tuple[float, float, float]
    k_zeta: tuple[float, float]
    k_psi: float
    k_omega: tuple[float, float, float]
    do_lambda_v: tuple[float, float, float]
    do_lambda_omega: tuple[float, float, float]
    filter_omega: float
    max_tilt_rad: float
    max_rate_rad_s: float
    tm_min_g: float
    c_zeta_g: float

    @classmethod
    def from_section(cls, s) -> "PPCGains":
        f = lambda v: tuple(float(x) for x in v)  # noqa: E731
        return cls(
            rho_pos=PerformanceFunction(f(s.rho0_m), f(s.rho_inf_m), s.rho_decay_1_s),
            rho_yaw=PerformanceFunction(f([s.rho0_yaw_rad]), f([s.rho_inf_yaw_rad]), s.rho_decay_1_s),
            k_p=f(s.k_p_1_s), k_v=f(s.k_v_1_s), k_zeta=f(s.k_zeta_1_s), k_psi=float(s.k_psi_1_s),
            k_omega=f(s.k_omega_1_s), do_lambda_v=f(s.do_lambda_v_1_s),
            do_lambda_omega=f(s.do_lambda_omega_1_s), filter_omega=float(s.filter_omega_rad_s),
            max_tilt_rad=float(s.max_tilt_rad), max_rate_rad_s=float(s.max_rate_rad_s), tm_min_g=float(s.tm_min_g),
            c_zeta_g=float(s.c_zeta_g),
        )


def _ppc_error(e, rho) -> tuple[list[float], list[float], list[float]]:
    """(xi, w, M) per axis of the error transformation; xi clamped to +-_XI_MAX."""
    xi = [min(max(float(ei) / ri, -_XI_MAX), _XI_MAX) for ei, ri in zip(e, rho)]
    return xi, [math.atanh(x) for x in xi], [1.0 / (ri * (1.0 - x * x)) for x, ri in zip(xi, rho)]


def _mat_vec(m, v) -> list[float]:
    """3x3 (nested lists) times a 3-vector, in scalars."""
    return [r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in m]


class PPCController:
    """Seed-003 law on the profile's seed-000 linear model (thrust + angular acceleration allocation).

    The law runs on Python floats per axis (its vectors have 2 or 3 components); the RBF basis and
    weight update are compiled (numba)."""

    def __init__(self, params: Wang2019Params, gains: PPCGains, rbf: dict, u_min_rad, u_max_rad, name: str = "ppc"):
        self.name = name
        self.params = params
        self.gains = gains
        self.alloc = LinearAllocation(params, u_min_rad, u_max_rad)
        self._b = np.array(params.b_1_s2).tolist()
        self._j = tuple(float(v) for v in params.inertia_kg_m2)
        self._a_key = tuple(tuple(r) for r in params.a_1_s)
        self._rbf = rbf
        self._dt: float | None = None  # step of the cached rate-model design
        self.reset()

    @classmethod
    def from_profile(cls, profile, name: str = "ppc") -> "PPCController":
        s = profile.gains(name)
        rbf = {k: s[f"rbf_{k}"] for k in ("nodes", "span", "width", "gamma_v", "sigma_v", "gamma_omega", "sigma_omega")}
        return cls(Wang2019Params.from_profile(profile), PPCGains.from_section(s), rbf,
                   profile.u_min_rad, profile.u_max_rad, name=name)

    # -- controller interface --------------------------------------------------------------

    def reset(self) -> None:
        """Forget all history; the next update starts the performance functions and observers."""
        r = self._rbf
        self.nn_v = RBFNetwork(3, 3, r["nodes"], r["span"], r["width"], r["gamma_v"], r["sigma_v"])
        self.nn_omega = RBFNetwork(3, 3, r["nodes"], r["span"], r["width"], r["gamma_omega"], r["sigma_omega"])
        self.filt_zeta = CommandFilter(2, self.gains.filter_omega)
        self.filt_omega = CommandFilter(3, self.gains.filter_omega)
        self.d_v_hat = [0.0, 0.0, 0.0]
        self.d_omega_hat = [0.0, 0.0, 0.0]
        self._lumped_v = [0.0, 0.0, 0.0]
        self._lumped_o = [0.0, 0.0, 0.0]
        self.t0_s: float | None = None
        self.rho_pos = self.gains.rho_pos
        self.rho_yaw = self.gains.rho_yaw
        self.envelope_violated = False
        self._prev: tuple | None = None  # (vel, rates, gamma, S(vel), S(rates)) at the previous step
        self._u_prev = [0.0, 0.0, 0.0, 0.0]

    def feedback_applied(self, u_applied_rad) -> None:
        """A lower layer applied a different input: the observers use it (saturation error)."""
        self._u_prev = [float(v) for v in u_applied_rad]

    def observer_status(self) -> ObserverStatus:
        """Lumped disturbance estimates (RBF + NDO) in seed-000 names d1..d6 (dw, dr, du, dv, dp, dq)."""
        dv, do = self._lumped_v, self._lumped_o
        return ObserverStatus(names=DISTURBANCE_NAMES, d_hat=np.array([dv[2], do[2], dv[0], dv[1], do[0], do[1]]),
                              d_hat_dot=np.zeros(6))

    def envelope_m(self, t_s: float) -> np.ndarray:
        """The prescribed position-error bound rho(t) per NED axis at absolute time ``t_s``."""
        t0 = 0.0 if self.t0_s is None else self.t0_s
        return np.array(self.rho_pos.derivs(t_s - t0)[0])

    # -- model terms ---------------------------------------------------------------------------

    def _thrust(self, w: float, dcol: float) -> float:
        p = self.params
        return -p.g_m_s2 + p.z_w_1_s * w + p.z_col_m_rad_s2 * dcol

    def _vel_model(self, vel, gamma, s_v: np.ndarray, dcol: float) -> list[float]:
        """g e3 + gamma Tm + W_V^T S(V): nominal V' (seed 003 Step 2 / seed 000 eq. 7); gamma = R e3,
        s_v = S(V)."""
        tm = self._thrust(vel[2], dcol)
        nn = (s_v @ self.nn_v.w).tolist()
        return [gamma[0] * tm + nn[0], gamma[1] * tm + nn[1], (gamma[2] * tm + self.params.g_m_s2) + nn[2]]

    def _rate_design(self, dt: float):
        """(Phi, phi1(A dt)^-1) of the sampled rate model as nested lists, for the last step size."""
        if dt != self._dt:
            phi, phi1_inv = _zoh_rate_model(self._a_key, round(dt, 9))
            self._dt, self._phi, self._phi1_inv = dt, phi.tolist(), phi1_inv.tolist()
        return self._phi, self._phi1_inv

    def _update_observers(self, vel, rates, gamma, s_v, dt_s: float) -> None:
        """Chen NDOs with the applied (saturated) input in the model (see module docstring)."""
        v0, o0, gamma0, s_v0, s_o0 = self._prev
        u = self._u_prev
        g = self.gains
        h0, h1 = self._vel_model(v0, gamma0, s_v0, u[0]), self._vel_model(vel, gamma, s_v, u[0])
        for i in range(3):
            raw_v = (vel[i] - v0[i]) / dt_s - 0.5 * (h0[i] + h1[i])
            a = math.exp(-g.do_lambda_v[i] * dt_s)
            self.d_v_hat[i] = a * self.d_v_hat[i] + (1.0 - a) * raw_v
        phi, phi1_inv = self._rate_design(dt_s)
        jx, jy, jz = self._j
        p, q, r = o0
        gyro = ((jy - jz) / jx * q * r, (jz - jx) / jy * p * r, (jx - jy) / jz * p * q)  # -J^-1 (O x J O)
        nn = (s_o0 @ self.nn_omega.w).tolist()
        forced = [bi[0] * u[0] + bi[1] * u[1] + bi[2] * u[2] + bi[3] * u[3] + gy + n
                  for bi, gy, n in zip(self._b, gyro, nn)]
        po = _mat_vec(phi, o0)
        raw_o = _mat_vec(phi1_inv, [(rates[i] - po[i]) / dt_s for i in range(3)])
        for i in range(3):
            a = math.exp(-g.do_lambda_omega[i] * dt_s)
            self.d_omega_hat[i] = a * self.d_omega_hat[i] + (1.0 - a) * (raw_o[i] - forced[i])

    # -- the law ---------------------------------------------------------------------------

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:
        """One control step; ``dt_s`` is the time since the previous call (ignored on the first)."""
        pos, vel = est.pos_ned_m.tolist(), est.vel_ned_m_s.tolist()
        euler, rates = est.euler_rad.tolist(), est.rates_frd_rad_s.tolist()
        if not all(map(math.isfinite, pos + vel + euler + rates)):
            raise ValueError("ppc: non-finite state estimate")
        first = self._prev is None
        dt = min(max(float(dt_s), 1e-4), 0.5)
        phi, th, psi = euler
        sf, cf, st, ct, sp, cp = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
        rot = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,  # R(Theta) rows 1, 2 and r33
               ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp, cf * ct)
        gamma = (rot[2], rot[5], rot[6])
        s_v, s_o = self.nn_v.basis(vel), self.nn_omega.basis(rates)
        if first:
            self._start(est, ref)
        else:
            self._update_observers(vel, rates, gamma, s_v, dt)
        cmd = self._law(est.t_s - self.t0_s, pos, vel, euler, rates, rot, s_v, s_o, ref, dt, first)
        if not all(map(math.isfinite, cmd.u_rad.tolist() + cmd.u_unsat_rad.tolist())):
            raise ValueError("ppc: non-finite command")
        self._prev = (vel, rates, gamma, s_v, s_o)
        self._u_prev = cmd.u_rad.tolist()
        return cmd

    def _start(self, est: StateEstimate, ref: Reference) -> None:
        """Start rho(t) now; widen rho0 where the initial error exceeds 0.9 rho0 (B-R need |e(0)| < rho0)."""
        self.t0_s = est.t_s
        e0 = np.abs(np.asarray(est.pos_ned_m) - ref.pos_ned_m[0])
        rp = self.gains.rho_pos
        self.rho_pos = PerformanceFunction(np.maximum(rp.rho0, e0 / 0.9), rp.rho_inf, rp.decay_1_s)
        ey = abs((est.euler_rad[2] - ref.yaw_rad[0] + math.pi) % (2 * math.pi) - math.pi)
        ry = self.gains.rho_yaw
        self.rho_yaw = PerformanceFunction(np.maximum(ry.rho0, ey / 0.9), ry.rho_inf, ry.decay_1_s)

    def _law(self, t: float, pos, vel, euler, rates, rot, s_v, s_o, ref: Reference, dt: float,
             first: bool) -> ControlCommand:
        g, G = self.params.g_m_s2, self.gains
        Pd0, Pd1, Pd2 = ref.pos_ned_m[:3].tolist()
        # Step 1: position, prescribed performance
        rho, rho_d, rho_dd = self.rho_pos.derivs(t)
        rho_inf = self.rho_pos.rho_inf
        e = [pos[i] - Pd0[i] for i in range(3)]
        if any(abs(ei) >= ri for ei, ri in zip(e, rho)):
            self.envelope_violated = True
        xi, w, M = _ppc_error(e, rho)
        kp = [G.k_p[i] * rho_inf[i] for i in range(3)]
        v_d = [Pd1[i] + rho_d[i] * xi[i] - kp[i] * w[i] for i in range(3)]
        xi_d = [(vel[i] - Pd1[i] - rho_d[i] * xi[i]) / rho[i] for i in range(3)]
        w_d = [xi_d[i] / (1.0 - xi[i] * xi[i]) for i in range(3)]
        v_d_dot = [Pd2[i] + rho_dd[i] * xi[i] + rho_d[i] * xi_d[i] - kp[i] * w_d[i] for i in range(3)]
        # Step 2: thrust magnitude and direction
        dv = [vel[i] - v_d[i] for i in range(3)]
        nn_v = (s_v @ self.nn_v.w).tolist()
        self._lumped_v = [nn_v[i] + self.d_v_hat[i] for i in range(3)]
        a_d = [v_d_dot[i] - G.k_v[i] * dv[i] - rho_inf[i] ** 2 * M[i] * w[i] - self._lumped_v[i] for i in range(3)]
        a_d[2] -= g
        sf, cf, ct = math.sin(euler[0]), math.cos(euler[0]), math.cos(euler[1])
        r11, r12, r13, r21, r22, r23, r33 = rot
        tm = min(a_d[2] / r33, -G.tm_min_g * g)
        zeta_d = [a_d[0] / tm, a_d[1] / tm]
        n = math.hypot(*zeta_d)
        s_max = math.sin(G.max_tilt_rad)
        if n > s_max:
            zeta_d = [z * (s_max / n) for z in zeta_d]
        # Step 3: reduced attitude zeta = [r13, r23], zeta' = Z [p, q]
        dz = [r13 - zeta_d[0], r23 - zeta_d[1]]
        if first:
            self.filt_zeta.reset(zeta_d)
            zeta_d_dot = [0.0, 0.0]
        else:
            zeta_d_dot = self.filt_zeta.update(zeta_d, dt)
        z00, z01, z10, z11 = -r12, r11, -r22, r21
        c_z = G.c_zeta_g * g
        b = [zeta_d_dot[i] - G.k_zeta[i] * dz[i] - tm * dv[i] / c_z for i in range(2)]
        det = z00 * z11 - z01 * z10
        pq_d = ((z11 * b[0] - z01 * b[1]) / det, (z00 * b[1] - z10 * b[0]) / det)  # Z^-1 b
        # Step 4: yaw, prescribed performance
        (rho_y,), (rho_y_d,), _ = self.rho_yaw.derivs(t)
        e_y = (euler[2] - float(ref.yaw_rad[0]) + math.pi) % (2 * math.pi) - math.pi
        if abs(e_y) >= rho_y:
            self.envelope_violated = True
        (xi_y,), (w_y,), (M_y,) = _ppc_error((e_y,), (rho_y,))
        rho_inf_y = self.rho_yaw.rho_inf[0]
        c_y = rho_inf_y**2
        psi_dot_d = float(ref.yaw_rad[1]) + rho_y_d * xi_y - G.k_psi * rho_inf_y * w_y
        r_d = (ct * psi_dot_d - sf * rates[1]) / cf
        # Step 5: angular rates -> angular acceleration
        lim = G.max_rate_rad_s
        om_d = [min(max(v, -lim), lim) for v in (pq_d[0], pq_d[1], r_d)]
        if first:
            self.filt_omega.reset(om_d)
            om_d_dot = [0.0, 0.0, 0.0]
        else:
            om_d_dot = self.filt_omega.update(om_d, dt)
        d_om = [rates[i] - om_d[i] for i in range(3)]
        cross = (c_z * z00 * dz[0] + c_z * z10 * dz[1], c_z * z01 * dz[0] + c_z * z11 * dz[1],  # c_zeta Z^T dzeta
                 c_y * M_y * (cf / ct) * w_y)
        alpha = [om_d_dot[i] - G.k_omega[i] * d_om[i] - cross[i] for i in range(3)]
        nn_o = (s_o @ self.nn_omega.w).tolist()
        self._lumped_o = [nn_o[i] + self.d_omega_hat[i] for i in range(3)]
        _, phi1_inv = self._rate_design(dt)
        omega_dot_req = [a - lo for a, lo in zip(_mat_vec(phi1_inv, alpha), self._lumped_o)]
        u_unsat, u_sat = self.alloc.inputs(tm, omega_dot_req, vel[2], rates)
        # adaptation (sigma-modification), driven by the velocity and rate errors
        if not first:
            self.nn_v.adapt(s_v, dv, dt)
            self.nn_omega.adapt(s_o, d_om, dt)
        sat = tuple(bool(a != b) for a, b in zip(u_sat, u_unsat))
        return ControlCommand(u_rad=u_sat, u_unsat_rad=u_unsat, rates_sp_frd_rad_s=np.array(om_d),
                              thrust_per_mass_m_s2=float(tm), saturated=sat)
