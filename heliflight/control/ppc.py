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
The observers and Steps 1-5 run compiled (``heliflight.control.ppc_kernel``, numba): in Python on
numpy 3-vectors one step took ~270 us.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from heliflight.control.allocation import LinearAllocation
from heliflight.control.ppc_kernel import (
    N_OUT,
    N_ST,
    XI_MAX,
    filter_step,
    law,
    ppc_error,
    rbf_adapt,
    rbf_basis,
    rho_derivs,
)
from heliflight.models.wang2019 import Wang2019Params
from heliflight.types import (
    DISTURBANCE_NAMES,
    ControlCommand,
    ObserverStatus,
    Reference,
    StateEstimate,
)

_XI_MAX = XI_MAX  # |e/rho| is clamped here (atanh = 3.0) if the envelope is ever left


@dataclass(frozen=True)
class PerformanceFunction:
    """rho(t) = (rho0 - rho_inf) e^(-l t) + rho_inf per axis (seed 003 eq. 17; Bechlioulis-Rovithakis)."""

    rho0: tuple[float, ...]
    rho_inf: tuple[float, ...]
    decay_1_s: float

    def __post_init__(self):
        object.__setattr__(self, "rho0", tuple(float(v) for v in self.rho0))
        object.__setattr__(self, "rho_inf", tuple(float(v) for v in self.rho_inf))

    def derivs(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rho, rho', rho'') per axis at time ``t_s`` since the start of the manoeuvre."""
        d = [rho_derivs(r0, ri, self.decay_1_s, t_s) for r0, ri in zip(self.rho0, self.rho_inf)]
        return tuple(np.array(v) for v in zip(*d))


class RBFNetwork:
    """Linearly parameterised Gaussian RBF approximator y = W^T S(x) with sigma-modification."""

    def __init__(self, n_in: int, n_out: int, nodes: int, span: float, width: float, gamma: float, sigma: float):
        self.centres = np.outer(np.linspace(-span, span, nodes), np.ones(n_in))
        self.inv_b2 = 1.0 / width**2
        self.gamma, self.sigma = gamma, sigma
        self.w = np.zeros((nodes, n_out))

    def basis(self, x) -> np.ndarray:
        return rbf_basis(self.centres, self.inv_b2, np.asarray(x, dtype=float))

    def __call__(self, x) -> np.ndarray:
        return self.basis(x) @ self.w

    def update(self, x, err, dt_s: float) -> None:
        """W' = Gamma (S(x) err^T - sigma W) (seed 003 eqs. 32/65), explicit Euler over dt."""
        rbf_adapt(self.w, self.basis(x), np.asarray(err, dtype=float), dt_s * self.gamma, self.sigma)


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


def _filter_dsg(omega: float, dt_s: float) -> np.ndarray:
    """The filter design packed as ``ppc_kernel.filter_step`` reads it."""
    phi, g0, g1 = _filter_design(omega, round(dt_s, 9))
    return np.concatenate((phi.ravel(), g0, g1))


class CommandFilter:
    """Second-order command filter giving a virtual control's derivative (Farrell et al. 2009).

    Driven by the linear interpolation of the sampled virtual control, so a ramp is differentiated
    exactly in steady state (a zero-order hold would add half a sample of lag). State ``f``: rows
    y, y', previous sample (the law's compiled step advances it in place)."""

    def __init__(self, n: int, omega_rad_s: float):
        self.omega = float(omega_rad_s)
        self.f = np.zeros((3, n))

    def reset(self, u) -> None:
        self.f[0], self.f[1], self.f[2] = u, 0.0, u

    def update(self, u, dt_s: float) -> np.ndarray:
        """Advance to the new sample ``u`` over dt; returns the derivative estimate."""
        filter_step(self.f, np.asarray(u, dtype=float), dt_s, _filter_dsg(self.omega, dt_s), 0)
        return self.f[1].copy()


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


def _ppc_error(e, rho) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(xi, w, M) per axis of the error transformation; xi clamped to +-_XI_MAX."""
    return tuple(np.array(v) for v in zip(*(ppc_error(float(ei), float(ri)) for ei, ri in zip(e, rho))))


class PPCController:
    """Seed-003 law on the profile's seed-000 linear model (thrust + angular acceleration allocation).

    The equation chain is compiled (``heliflight.control.ppc_kernel``); this class holds its states
    and packs the model, gains and per-step-size designs for it."""

    def __init__(self, params: Wang2019Params, gains: PPCGains, rbf: dict, u_min_rad, u_max_rad, name: str = "ppc"):
        self.name = name
        self.params = params
        self.gains = gains
        self.alloc = LinearAllocation(params, u_min_rad, u_max_rad)
        self._a_key = tuple(tuple(r) for r in params.a_1_s)
        self._rbf = rbf
        p = params
        self._prm = np.concatenate(([p.g_m_s2, p.z_w_1_s, p.z_col_m_rad_s2], p.inertia_kg_m2, np.ravel(p.a_1_s),
                                    np.ravel(p.b_1_s2))).astype(float)
        G = gains
        self._gains = np.array([*G.k_p, *G.k_v, *G.k_zeta, G.k_psi, *G.k_omega, *G.do_lambda_v, *G.do_lambda_omega,
                                G.tm_min_g, G.c_zeta_g, G.max_tilt_rad, G.max_rate_rad_s, 1.0 / rbf["width"] ** 2,
                                rbf["gamma_v"], rbf["sigma_v"], rbf["gamma_omega"], rbf["sigma_omega"]], dtype=float)
        self._dt: float | None = None  # step size of the cached design
        self._out = np.zeros(N_OUT)
        self.reset()
        z = np.zeros(3)  # load the compiled chain now, not in the first control cycle
        self._kernel(z, z, z, z, np.zeros((5, 3)), np.zeros(5), 0.0, 0.02, True)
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
        self._st = np.zeros(N_ST)  # observer states and the previous step (ppc_kernel's packing)
        self._s_prev = np.zeros((2, r["nodes"]))
        self.t0_s: float | None = None
        self.rho_pos = self.gains.rho_pos
        self.rho_yaw = self.gains.rho_yaw
        self._rho = self._pack_rho()
        self._started = False

    @property
    def envelope_violated(self) -> bool:
        """Whether a position or yaw error has reached its envelope rho(t) since the reset."""
        return bool(self._st[25])

    def feedback_applied(self, u_applied_rad) -> None:
        """A lower layer applied a different input: the observers use it (saturation error)."""
        self._st[21:25] = u_applied_rad

    def observer_status(self) -> ObserverStatus:
        """Lumped disturbance estimates (RBF + NDO) in seed-000 names d1..d6 (dw, dr, du, dv, dp, dq)."""
        dv, do = self._st[6:9], self._st[9:12]
        return ObserverStatus(names=DISTURBANCE_NAMES, d_hat=np.array([dv[2], do[2], dv[0], dv[1], do[0], do[1]]),
                              d_hat_dot=np.zeros(6))

    def envelope_m(self, t_s: float) -> np.ndarray:
        """The prescribed position-error bound rho(t) per NED axis at absolute time ``t_s``."""
        t0 = 0.0 if self.t0_s is None else self.t0_s
        return self.rho_pos.derivs(t_s - t0)[0]

    # -- the law ---------------------------------------------------------------------------

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:
        """One control step; ``dt_s`` is the time since the previous call (ignored on the first)."""
        first = not self._started
        dt = min(max(float(dt_s), 1e-4), 0.5)
        if first:
            if not all(math.isfinite(v) for a in (est.pos_ned_m, est.euler_rad) for v in a):
                raise ValueError("ppc: non-finite state estimate")
            self._start(est, ref)
        out = self._kernel(est.pos_ned_m, est.vel_ned_m_s, est.euler_rad, est.rates_frd_rad_s, ref.pos_ned_m,
                           ref.yaw_rad, est.t_s - self.t0_s, dt, first)
        if out[7]:
            raise ValueError("ppc: non-finite state estimate")
        self._started = True
        tm = float(out[3])
        u_unsat, u_sat = self.alloc.inputs(tm, out[4:7], float(est.vel_ned_m_s[2]), est.rates_frd_rad_s)
        if not all(map(math.isfinite, u_unsat.tolist())):
            raise ValueError("ppc: non-finite command")
        self._st[21:25] = u_sat  # the observers' input over the coming interval
        return ControlCommand(u_rad=u_sat, u_unsat_rad=u_unsat, rates_sp_frd_rad_s=out[0:3].copy(),
                              thrust_per_mass_m_s2=tm,
                              saturated=tuple(bool(a != b) for a, b in zip(u_sat.tolist(), u_unsat.tolist())))

    def _kernel(self, pos, vel, euler, rates, pos_ref, yaw_ref, t: float, dt: float, first: bool) -> np.ndarray:
        """Run the compiled chain (``ppc_kernel.law``) on the law's states; its ``out`` array."""
        if dt != self._dt:  # the design of the last step size is kept (real-time steps jitter)
            phi, phi1_inv = _zoh_rate_model(self._a_key, round(dt, 9))
            self._dt = dt
            self._dsg = np.concatenate((phi.ravel(), phi1_inv.ravel(), _filter_dsg(self.gains.filter_omega, dt)))
        f = lambda a: np.asarray(a, dtype=float)  # noqa: E731
        law(f(pos), f(vel), f(euler), f(rates), f(pos_ref), f(yaw_ref), t, dt, first, self._prm, self._gains,
            self._rho, self._dsg, self._st, self.filt_zeta.f, self.filt_omega.f, self.nn_v.centres, self.nn_v.w,
            self.nn_omega.w, self._s_prev, self._out)
        return self._out

    def _pack_rho(self) -> np.ndarray:
        rp, ry = self.rho_pos, self.rho_yaw
        return np.array([*rp.rho0, *rp.rho_inf, ry.rho0[0], ry.rho_inf[0], rp.decay_1_s])

    def _start(self, est: StateEstimate, ref: Reference) -> None:
        """Start rho(t) now; widen rho0 where the initial error exceeds 0.9 rho0 (B-R need |e(0)| < rho0)."""
        self.t0_s = est.t_s
        e0 = np.abs(np.asarray(est.pos_ned_m) - ref.pos_ned_m[0])
        rp = self.gains.rho_pos
        self.rho_pos = PerformanceFunction(np.maximum(rp.rho0, e0 / 0.9), rp.rho_inf, rp.decay_1_s)
        ey = abs((est.euler_rad[2] - ref.yaw_rad[0] + math.pi) % (2 * math.pi) - math.pi)
        ry = self.gains.rho_yaw
        self.rho_yaw = PerformanceFunction(np.maximum(ry.rho0, ey / 0.9), ry.rho_inf, ry.decay_1_s)
        self._rho = self._pack_rho()
