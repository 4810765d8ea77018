"""Pure fitting of the models `heliflight identify` estimates: no I/O, numbers in, fits out.

- Closed rate loop of the autopilot (command -> measured body rate), per axis:
  ``y = K * wn^2 / (s^2 + 2 zeta wn s + wn^2) * exp(-s T) * u + bias`` (second order plus dead
  time, the classic low-order fit of a closed loop: Tischler & Remple, *Aircraft and Rotorcraft
  System Identification*, 2nd ed., ch. 11 "equivalent systems"), or first order
  ``K / (tau s + 1) * exp(-s T)``.
- Heave of seed 000 (Wang et al. 2019, eq. 7 at hover): ``w' = Zw w + Zc c + a0`` with ``c`` the
  normalised collective; the hover collective is ``-a0 / Zc``.
- Angular dynamics of seed 000 (eq. 7): ``Omega' = A Omega + B U + c`` by least squares on
  servo-level data (equation error, rates differentiated by a central difference).

Fits are output-error on the simulated response (``scipy.optimize.least_squares``); the input is
held between samples (zero-order hold) and the model is simulated on a uniform grid of
``grid_dt_s``. Fit quality is VAF = 1 - var(y - y_hat) / var(y) (in %); the confidence of each
parameter is its 1-sigma standard error from the Jacobian at the optimum.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

GRID_DT_S = 0.001


def vaf_pct(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Variance accounted for, in %: 100 (1 - var(y - y_hat) / var(y)); -inf if y is constant."""
    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    v = float(np.var(y))
    if v <= 0.0:
        return -math.inf
    return 100.0 * (1.0 - float(np.var(y - y_hat)) / v)


def hold_on_grid(t_s: np.ndarray, u: np.ndarray, grid_t_s: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples (t_s, u) evaluated at grid_t_s (before the first: the first)."""
    idx = np.searchsorted(t_s, grid_t_s, side="right") - 1
    return np.asarray(u, float)[np.clip(idx, 0, len(t_s) - 1)]


@dataclass(frozen=True)
class RateLoopFit:
    """One axis' closed rate loop: gain, natural frequency, damping, delay (order 1: tau_s)."""

    axis: str
    order: int
    gain: float
    wn_rad_s: float
    zeta: float
    tau_s: float  # first order: time constant; second order: equivalent 2 zeta / wn
    delay_s: float
    bias_rad_s: float
    vaf_pct: float
    stderr: dict = field(default_factory=dict)
    window_s: tuple[float, float] = (0.0, 0.0)
    n_samples: int = 0
    at_bound: tuple[str, ...] = ()  # parameters the optimum holds on a bound of the search (not a minimum)

    @property
    def lag_s(self) -> float:
        """Delay plus equivalent first-order lag: the phase-lag time at low frequency."""
        return self.delay_s + self.tau_s

    def bandwidth_rad_s(self) -> float:
        """-3 dB frequency of the delay-free part (first order: 1/tau)."""
        if self.order == 1:
            return 1.0 / self.tau_s
        z2 = self.zeta ** 2
        return self.wn_rad_s * math.sqrt(1 - 2 * z2 + math.sqrt((1 - 2 * z2) ** 2 + 1))


def _discrete(order: int, gain: float, a: float, b: float, dt_s: float):
    """ZOH-discretised (num, den) of K/(tau s+1) (a = tau) or K wn^2/(s^2+2 zeta wn s+wn^2) (a = wn, b = zeta)."""
    if order == 1:
        ad = math.exp(-dt_s / a)
        return np.array([0.0, gain * (1.0 - ad)]), np.array([1.0, -ad])
    wn, zeta = a, b
    if abs(zeta - 1.0) < 1e-6:
        zeta = 1.0 + 1e-6  # the closed form below needs distinct poles
    # e^(A dt) of A = [[0, 1], [-wn^2, -2 zeta wn]] by Sylvester's formula (distinct poles l1, l2)
    root = cmath.sqrt(zeta * zeta - 1.0)
    l1, l2 = wn * (-zeta + root), wn * (-zeta - root)
    e1, e2 = cmath.exp(l1 * dt_s), cmath.exp(l2 * dt_s)
    c0 = ((l1 * e2 - l2 * e1) / (l1 - l2)).real
    c1 = ((e1 - e2) / (l1 - l2)).real
    a11, a12 = c0, c1
    a21, a22 = -wn * wn * c1, c0 - 2.0 * zeta * wn * c1
    # Bd = A^-1 (Ad - I) [0, K wn^2]^T, A^-1 = [[-2 zeta / wn, -1 / wn^2], [1, 0]]
    g = gain * wn * wn
    b1 = (-2.0 * zeta / wn * a12 - (a22 - 1.0) / (wn * wn)) * g
    b2 = a12 * g
    # y = x1 of x+ = Ad x + Bd u: C adj(zI - Ad) Bd / det(zI - Ad)
    return np.array([0.0, b1, a12 * b2 - a22 * b1]), np.array([1.0, -(a11 + a22), a11 * a22 - a12 * a21])


def simulate_rate_loop(t_cmd_s: np.ndarray, cmd: np.ndarray, t_out_s: np.ndarray, *, order: int, gain: float,
                       wn_rad_s: float = 0.0, zeta: float = 0.0, tau_s: float = 0.0, delay_s: float = 0.0,
                       bias: float = 0.0, grid_dt_s: float = GRID_DT_S, y0: float | None = None) -> np.ndarray:
    """Response at t_out_s of the rate-loop model to the held command (t_cmd_s, cmd).

    The model starts at rest in the state of the first held command (steady state ``gain*cmd[0]``).
    """
    t0 = min(t_cmd_s[0], t_out_s[0])
    grid = np.arange(t0, t_out_s[-1] + grid_dt_s, grid_dt_s)
    u = hold_on_grid(t_cmd_s, cmd, grid - delay_s)
    a, b = (tau_s, 0.0) if order == 1 else (wn_rad_s, zeta)
    num, den = _discrete(order, gain, a, b, grid_dt_s)
    u0 = u[0]
    y = lfilter(num, den, u - u0) + gain * u0
    return np.interp(t_out_s, grid, y) + bias


def _stderr(res, names: list[str]) -> dict:
    J = res.jac
    dof = max(1, J.shape[0] - J.shape[1])
    s2 = 2.0 * res.cost / dof
    try:
        cov = np.linalg.pinv(J.T @ J) * s2
        return {n: float(math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(names)}
    except np.linalg.LinAlgError:
        return {n: math.nan for n in names}


def _profile_stderr(d: np.ndarray, sse: np.ndarray, dof: int) -> float:
    """1-sigma error of a parameter from its profile sum of squares: SSE(d) ~ SSE0 + q (d - d0)^2,
    var = s^2 / q (the others re-optimised at each d, so correlations are included)."""
    if len(d) < 3:
        return math.nan
    q = float(np.polyfit(d, sse, 2)[0])
    s2 = float(np.min(sse)) / max(1, dof)
    return math.sqrt(s2 / q) if q > 0 else math.inf


Segment = tuple  # (t_cmd_s, cmd, t_meas_s, meas): one manoeuvre's input and measured rate


def _segment(t_cmd_s, cmd, t_meas_s, meas, window_s, max_delay_s: float, axis: str) -> Segment:
    """The finite samples of one window (the input from before it: the model starts at rest there)."""
    t_cmd_s, cmd = np.asarray(t_cmd_s, float), np.asarray(cmd, float)
    t_meas_s, meas = np.asarray(t_meas_s, float), np.asarray(meas, float)
    if window_s is not None:
        m = (t_meas_s >= window_s[0]) & (t_meas_s <= window_s[1])
        t_meas_s, meas = t_meas_s[m], meas[m]
        mc = (t_cmd_s >= window_s[0] - max_delay_s - 1.0) & (t_cmd_s <= window_s[1])
        t_cmd_s, cmd = t_cmd_s[mc], cmd[mc]
    ok = np.isfinite(meas)
    t_meas_s, meas = t_meas_s[ok], meas[ok]
    okc = np.isfinite(cmd)
    t_cmd_s, cmd = t_cmd_s[okc], cmd[okc]
    if len(t_meas_s) < 10 or len(t_cmd_s) < 2 or np.ptp(cmd) <= 0:
        raise ValueError(f"axis {axis or '?'}: not enough excitation to fit a rate loop "
                         f"({len(t_meas_s)} samples, command range {np.ptp(cmd) if len(cmd) else 0:.3g})")
    return t_cmd_s, cmd, t_meas_s, meas


def fit_rate_loop(t_cmd_s, cmd, t_meas_s, meas, *, axis: str = "", order: int = 2,
                  window_s: tuple[float, float] | None = None, max_delay_s: float = 0.3,
                  grid_dt_s: float = GRID_DT_S, gain_bounds: tuple[float, float] = (0.05, 20.0),
                  gain0: float = 1.0, bias_bound: float = 10.0, min_delay_s: float = 0.0) -> RateLoopFit:
    """Fit the closed rate loop of one axis from commanded vs measured body rate (rad/s).

    The delay is searched on a grid (10 ms, then 1 ms around the best) from ``min_delay_s`` (the
    hardware's own transport: a fit may otherwise trade dead time for dynamics below it) because the
    cost is not smooth in it; gain, dynamics and bias by least squares at each delay.
    """
    seg = _segment(t_cmd_s, cmd, t_meas_s, meas, window_s, max_delay_s, axis)
    return fit_segments([seg], axis=axis, order=order, max_delay_s=max_delay_s, grid_dt_s=grid_dt_s,
                        gain_bounds=gain_bounds, gain0=gain0, bias_bound=bias_bound, min_delay_s=min_delay_s)


def fit_segments(segments: list[Segment], *, axis: str = "", order: int = 2, max_delay_s: float = 0.3,
                 grid_dt_s: float = GRID_DT_S, gain_bounds: tuple[float, float] = (0.05, 20.0),
                 gain0: float = 1.0, bias_bound: float = 10.0, min_delay_s: float = 0.0) -> RateLoopFit:
    """``fit_rate_loop`` on one or more manoeuvres at once: one gain, dynamics and delay, a bias per
    manoeuvre (its trim), each simulated from rest at its own start; the fit's bias is their
    sample-weighted mean. Several manoeuvres pin the delay that one alone trades for dynamics."""
    n_seg = len(segments)
    meas = np.concatenate([sg[3] for sg in segments])
    dyn = ["gain", "tau_s"] if order == 1 else ["gain", "wn_rad_s", "zeta"]
    names = dyn + ["bias"] + [f"bias{k}" for k in range(1, n_seg)]
    x0 = ([gain0, 0.1] if order == 1 else [gain0, 15.0, 0.5]) + [0.0] * n_seg
    bb = bias_bound
    lo = ([gain_bounds[0], 0.002] if order == 1 else [gain_bounds[0], 1.0, 0.05]) + [-bb] * n_seg
    hi = ([gain_bounds[1], 5.0] if order == 1 else [gain_bounds[1], 200.0, 3.0]) + [bb] * n_seg
    nd = len(dyn)

    def model(x, delay):
        kw = dict(order=1, gain=x[0], tau_s=x[1]) if order == 1 else dict(order=2, gain=x[0], wn_rad_s=x[1], zeta=x[2])
        return np.concatenate([simulate_rate_loop(tc, c, tm, delay_s=delay, bias=x[nd + k], grid_dt_s=grid_dt_s, **kw)
                               for k, (tc, c, tm, _) in enumerate(segments)])

    def solve(delay, start):
        return least_squares(lambda x: model(x, delay) - meas, start, bounds=(lo, hi), method="trf",
                             x_scale="jac", max_nfev=200)

    # two starts (well damped; ringing near 5 Hz, as ArduPilot's heli loops) against local optima
    starts = [x0] if order == 1 else [x0, [gain0, 30.0, 0.25] + [0.0] * n_seg]
    best = None
    for start in starts:
        prev = None
        for delay in np.arange(min_delay_s, max_delay_s + 1e-9, 0.01):
            r = solve(delay, start if prev is None else prev.x)
            prev = r
            if best is None or r.cost < best[1].cost:
                best = (delay, r)
    d0 = best[0]
    profile_d, profile_s = [], []
    for delay in np.arange(max(min_delay_s, d0 - 0.009), d0 + 0.0091, 0.001):
        r = solve(delay, best[1].x)
        profile_d.append(delay)
        profile_s.append(2.0 * r.cost)
        if r.cost < best[1].cost:
            best = (delay, r)
    delay, res = best
    x = res.x
    y_hat = model(x, delay)
    err = _stderr(res, names)
    err["delay_s"] = _profile_stderr(np.array(profile_d), np.array(profile_s), len(meas) - len(x) - 1)
    win = (float(min(sg[2][0] for sg in segments)), float(max(sg[2][-1] for sg in segments)))
    bound = tuple(n for n, a in zip(names, res.active_mask) if a != 0)
    weights = np.array([len(sg[3]) for sg in segments], float)
    bias = float(np.dot(weights, x[nd:]) / weights.sum())
    if order == 1:
        return RateLoopFit(axis, 1, float(x[0]), 1.0 / float(x[1]), 1.0, float(x[1]), float(delay), bias,
                           vaf_pct(meas, y_hat), err, win, len(meas), bound)
    return RateLoopFit(axis, 2, float(x[0]), float(x[1]), float(x[2]), 2.0 * float(x[2]) / float(x[1]),
                       float(delay), bias, vaf_pct(meas, y_hat), err, win, len(meas), bound)


def predict_rate_loop(fit: RateLoopFit, t_cmd_s, cmd, t_out_s, bias: float | None = None) -> np.ndarray:
    """The fitted model's response to another command history (for validation)."""
    return simulate_rate_loop(np.asarray(t_cmd_s, float), np.asarray(cmd, float), np.asarray(t_out_s, float),
                              order=fit.order, gain=fit.gain, wn_rad_s=fit.wn_rad_s, zeta=fit.zeta,
                              tau_s=fit.tau_s, delay_s=fit.delay_s,
                              bias=fit.bias_rad_s if bias is None else bias)


@dataclass(frozen=True)
class HeaveFit:
    """Heave w' = Zw w + Zc (c - c_hover) (NED, w down positive), c the normalised collective 0..1."""

    z_w_1_s: float
    z_c_m_s2: float  # per unit of normalised collective (negative: more collective climbs)
    hover_collective: float
    delay_s: float
    vaf_pct: float
    stderr: dict = field(default_factory=dict)
    window_s: tuple[float, float] = (0.0, 0.0)
    n_samples: int = 0


def simulate_heave(t_col_s, col, t_out_s, *, z_w_1_s: float, z_c_m_s2: float, hover_collective: float,
                   delay_s: float = 0.0, w0_m_s: float = 0.0, grid_dt_s: float = 0.002) -> np.ndarray:
    """Vertical velocity (NED, m/s) at t_out_s of the heave model driven by the held collective."""
    t_col_s, col, t_out_s = (np.asarray(a, float) for a in (t_col_s, col, t_out_s))
    grid = np.arange(min(t_col_s[0], t_out_s[0]), t_out_s[-1] + grid_dt_s, grid_dt_s)
    u = hold_on_grid(t_col_s, col, grid - delay_s) - hover_collective
    ad = math.exp(z_w_1_s * grid_dt_s)
    bd = (ad - 1.0) / z_w_1_s * z_c_m_s2 if z_w_1_s != 0 else z_c_m_s2 * grid_dt_s
    w, _ = lfilter([0.0, bd], [1.0, -ad], u, zi=[ad * w0_m_s])
    return np.interp(t_out_s, grid, w)


def fit_heave(t_col_s, col, t_w_s, w_m_s, *, window_s: tuple[float, float] | None = None,
              max_delay_s: float = 0.3) -> HeaveFit:
    """Fit Zw, Zc and the hover collective from collective (0..1) and NED vertical velocity (m/s)."""
    t_col_s, col, t_w_s, w_m_s = (np.asarray(a, float) for a in (t_col_s, col, t_w_s, w_m_s))
    if window_s is not None:
        m = (t_w_s >= window_s[0]) & (t_w_s <= window_s[1])
        t_w_s, w_m_s = t_w_s[m], w_m_s[m]
        mc = (t_col_s >= window_s[0] - max_delay_s - 1.0) & (t_col_s <= window_s[1])
        t_col_s, col = t_col_s[mc], col[mc]
    ok = np.isfinite(w_m_s)
    t_w_s, w_m_s = t_w_s[ok], w_m_s[ok]
    if len(t_w_s) < 10 or len(col) < 2 or np.ptp(col) <= 0:
        raise ValueError("heave: not enough collective excitation to fit Zw and Zcol")
    w0 = float(w_m_s[0])
    names = ["z_w_1_s", "z_c_m_s2", "hover_collective"]

    def model(x, d):
        return simulate_heave(t_col_s, col, t_w_s, z_w_1_s=x[0], z_c_m_s2=x[1], hover_collective=x[2],
                              delay_s=d, w0_m_s=w0)

    x0 = [-1.0, -20.0, float(np.median(col))]
    bounds = ([-30.0, -1000.0, 0.0], [-0.01, -0.01, 1.0])
    best = None
    for d in np.arange(0.0, max_delay_s + 1e-9, 0.01):
        r = least_squares(lambda x: model(x, d) - w_m_s, x0 if best is None else best[1].x, bounds=bounds,
                          x_scale="jac", max_nfev=200)
        if best is None or r.cost < best[1].cost:
            best = (d, r)
    d, res = best
    return HeaveFit(float(res.x[0]), float(res.x[1]), float(res.x[2]), float(d),
                    vaf_pct(w_m_s, model(res.x, d)), _stderr(res, names),
                    (float(t_w_s[0]), float(t_w_s[-1])), len(w_m_s))


@dataclass(frozen=True)
class AngularFit:
    """Seed-000 angular model Omega' = A Omega + B U + c (eq. 7 without gyroscopic terms)."""

    a_1_s: np.ndarray  # 3x3
    b_1_s2: np.ndarray  # 3x4, columns U = [dcol, dlon, dlat, dped]
    c_rad_s2: np.ndarray  # 3
    vaf_pct: tuple[float, float, float]
    stderr_a: np.ndarray
    stderr_b: np.ndarray
    window_s: tuple[float, float] = (0.0, 0.0)
    n_samples: int = 0


# which entries of A and B eq. (6) lets be non-zero (the profile's structure)
A_STRUCTURE = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], bool)
B_STRUCTURE = np.array([[0, 0, 1, 0], [0, 1, 0, 0], [1, 0, 0, 1]], bool)


def fit_angular(t_s, rates_rad_s, u_rad, *, delay_s: float = 0.0,
                window_s: tuple[float, float] | None = None) -> AngularFit:
    """Least-squares A, B (structure of eq. 6) and a constant from rates (N x 3) and inputs (N x 4).

    The input is shifted by ``delay_s`` (servo delay) before regression; VAF is of the rate
    derivative per axis.
    """
    t = np.asarray(t_s, float)
    w = np.asarray(rates_rad_s, float).reshape(len(t), 3)
    u = np.asarray(u_rad, float).reshape(len(t), 4)
    if window_s is not None:
        m = (t >= window_s[0]) & (t <= window_s[1])
        t, w, u = t[m], w[m], u[m]
    if len(t) < 20:
        raise ValueError("angular: fewer than 20 samples of servo-level data")
    ud = np.column_stack([np.interp(t - delay_s, t, u[:, j]) for j in range(4)])
    wd = np.gradient(w, t, axis=0)
    ok = np.all(np.isfinite(wd), axis=1) & np.all(np.isfinite(ud), axis=1) & np.all(np.isfinite(w), axis=1)
    a, b = np.zeros((3, 3)), np.zeros((3, 4))
    ea, eb = np.zeros((3, 3)), np.zeros((3, 4))
    c = np.zeros(3)
    vafs = []
    for i in range(3):
        cols = [w[ok, j] for j in range(3) if A_STRUCTURE[i, j]] + [ud[ok, j] for j in range(4) if B_STRUCTURE[i, j]]
        X = np.column_stack(cols + [np.ones(ok.sum())])
        y = wd[ok, i]
        theta, *_ = np.linalg.lstsq(X, y, rcond=None)
        resid = y - X @ theta
        s2 = float(resid @ resid) / max(1, len(y) - X.shape[1])
        se = np.sqrt(np.maximum(np.diag(np.linalg.pinv(X.T @ X)) * s2, 0.0))
        k = 0
        for j in range(3):
            if A_STRUCTURE[i, j]:
                a[i, j], ea[i, j] = theta[k], se[k]
                k += 1
        for j in range(4):
            if B_STRUCTURE[i, j]:
                b[i, j], eb[i, j] = theta[k], se[k]
                k += 1
        c[i] = theta[k]
        vafs.append(vaf_pct(y, X @ theta))
    return AngularFit(a, b, c, tuple(vafs), ea, eb, (float(t[0]), float(t[-1])), int(ok.sum()))


# the servo input that drives each body axis in eq. (6) (U = [dcol, dlon, dlat, dped]): p <- dlat,
# q <- dlon, r <- dped
SERVO_OF_AXIS = (2, 1, 3)


@dataclass(frozen=True)
class ServoAngularFit:
    """Seed-000 A, B (diagonal of eq. 6) and the servo delay from per-axis output-error fits.

    Each axis ``i`` is fitted as servo ``U[SERVO_OF_AXIS[i]]`` (rad) -> body rate (rad/s) with
    ``fit_servo_segments`` (second order + delay, or first order). The seed-000 first-order row
    ``Omega_i' = A_ii Omega_i + B_ij U_j + c_i`` is its low-frequency equivalent: time constant
    ``tau = 2 zeta / wn`` (order 2) or ``tau`` (order 1), ``A_ii = -1 / tau``, ``B_ij = K / tau``,
    ``c_i = bias / tau`` (the rate bias is the hover trim's). ArduPilot's SIM_Helicopter.cpp
    (conventional frame) has exactly this at low frequency: flapping ``b1s' = -p - b1s / tf + Lflt
    ctrl / tf`` and ``p' = Lb1s b1s`` give ``tau = 1 / (tf Lb1s)`` and ``K = Lflt / tf`` per unit
    of its cyclic, behind its 50 ms servo buffer.
    """

    axes: tuple[RateLoopFit | None, RateLoopFit | None, RateLoopFit | None]

    def _row(self, i: int) -> tuple[float, float, float] | None:
        f = self.axes[i]
        if f is None:
            return None
        return -1.0 / f.tau_s, f.gain / f.tau_s, f.bias_rad_s / f.tau_s

    def a_diag_1_s(self) -> list[float | None]:
        return [None if r is None else r[0] for r in map(self._row, range(3))]

    def b_1_s2(self) -> list[float | None]:
        """B[i, SERVO_OF_AXIS[i]] per axis."""
        return [None if r is None else r[1] for r in map(self._row, range(3))]

    def c_rad_s2(self) -> list[float | None]:
        return [None if r is None else r[2] for r in map(self._row, range(3))]

    def delay_s(self) -> float | None:
        """The servo delay: the largest of the identified axes' (one buffer in front of every servo)."""
        d = [f.delay_s for f in self.axes if f is not None]
        return max(d) if d else None


def servo_segment(t_u_s, u_rad, t_meas_s, meas_rad_s, window_s, axis: str, max_delay_s: float = 0.2) -> Segment:
    """One manoeuvre of servo (rad, held between its samples) -> body rate (rad/s) data."""
    return _segment(t_u_s, u_rad, t_meas_s, meas_rad_s, window_s, max_delay_s, axis)


def fit_servo_segments(segments: list[Segment], *, axis: str, order: int = 2, max_delay_s: float = 0.2,
                       grid_dt_s: float = GRID_DT_S) -> RateLoopFit:
    """Servo (rad) -> body rate (rad/s) of one axis, output error, on one or more manoeuvres at once:
    the model and search of ``fit_rate_loop`` (``fit_segments``), the gain in rad/s per rad of blade
    pitch, started from the static gain (regression of rate on servo), either sign (the servo's
    direction)."""
    u_at = np.concatenate([np.interp(tm, tc, c) for tc, c, tm, _ in segments])
    y = np.concatenate([sg[3] for sg in segments])
    var = float(np.var(u_at))
    k0 = float(np.cov(u_at, y)[0, 1] / var) if var > 0 and len(y) > 2 else 1.0
    k0 = k0 if abs(k0) > 0.5 else math.copysign(0.5, k0 or 1.0)
    return fit_segments(segments, axis=axis, order=order, max_delay_s=max_delay_s, grid_dt_s=grid_dt_s,
                        gain_bounds=(-2000.0, 2000.0), gain0=k0, bias_bound=100.0)
