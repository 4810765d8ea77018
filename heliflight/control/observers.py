"""Disturbance observers: GPIO of seed 000 types (12) and (14), and the nonlinear DO (46)/(48).

All are pure objects: ``update(measurement, input, dt_s)`` advances the observer to the time of
``measurement``; ``input`` is the known model term h held over the interval that ends there.

Discretisation of the GPIO (stated, tested): the GPIO is a Luenberger observer of the chain of
integrators that models the channel and the disturbance as a polynomial in time (Sira-Ramirez).
We discretise that internal model exactly (zero-order-hold h; Phi = exp(A dt) has entries
dt^k/k!) and place the discrete error poles at z_i = exp(s_i dt), where s_i are the roots of the
paper's characteristic polynomial s^n + beta_1 s^(n-1) + ... + beta_n (the one of A_i in (13) and
B_i in (15)). The estimate is the filtered one (corrected with the newest measurement). This is
exact for polynomial disturbances of the modelled degree at any step, has the continuous GPIO's
transient, and tends to the continuous GPIO as dt -> 0 (tests compare both).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from heliflight.jit import njit


@lru_cache(maxsize=256)
def _gpio_design(n: int, h_index: int, gains: tuple[float, ...], dt_key: float):
    dt = dt_key
    # scaled coordinates x = T xs, T = diag(dt^-i): Phi_s[i, j] = 1/(j-i)!, well conditioned
    phi_s = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            phi_s[i, j] = 1.0 / math.factorial(j - i)
    poles = np.roots(np.concatenate(([1.0], np.asarray(gains, dtype=float))))
    c = np.zeros(n)
    c[0] = 1.0
    obs = np.array([c @ np.linalg.matrix_power(phi_s, k) for k in range(n)])
    # p(Phi) as the product of (Phi - z_i I): the poles cluster near z = 1 for small dt, where the
    # expanded polynomial coefficients would cancel catastrophically.
    p_phi = np.eye(n, dtype=complex)
    for z in np.exp(poles * dt):
        p_phi = p_phi @ (phi_s - z * np.eye(n))
    p_phi = p_phi.real
    en = np.zeros(n)
    en[-1] = 1.0
    k_s = p_phi @ np.linalg.solve(obs, en)  # Ackermann: predictor gain, scaled
    t = dt ** -np.arange(n, dtype=float)
    phi = phi_s * np.outer(t, 1.0 / t)
    k = t * k_s
    l_filter = np.linalg.solve(phi, k)  # filter gain: x+ = x- + L (y - x-_0), Phi L = K
    gamma = np.array([dt ** (h_index - i + 1) / math.factorial(h_index - i + 1) if i <= h_index else 0.0 for i in range(n)])
    for a in (phi, gamma, l_filter):
        a.setflags(write=False)
    return phi, gamma, l_filter


def _dt_key(dt_s: float) -> float:
    """Quantise dt to 1e-5 relative so jittery real-time steps reuse cached designs."""
    if not (dt_s > 0.0 and math.isfinite(dt_s)):
        raise ValueError(f"observer step must be positive and finite, got {dt_s!r}")
    e = math.floor(math.log10(dt_s))
    return round(dt_s, 5 - e)


class GPIO:
    """Generalized proportional-integral observer, seed 000 eq. (12) or (14).

    kind 12 (second-order channel): states [X1, X2, d, d', ...] estimate position X1, velocity X2,
    the disturbance d (= xi_3) and its derivatives; h enters X2' = h + d.
    kind 14 (first-order channel): states [X1, d, d', ...]; h enters X1' = h + d; d = xi_2.
    ``gains`` are beta_1..beta_n; the order n (number of observer states) is ``len(gains)``.
    """

    def __init__(self, kind: int, gains, name: str = ""):
        if kind not in (12, 14):
            raise ValueError("GPIO kind must be 12 or 14 (seed 000 equation numbers)")
        self.kind = kind
        self.gains = tuple(float(b) for b in gains)
        self.n = len(self.gains)
        self.d_index = 2 if kind == 12 else 1
        if self.n <= self.d_index:
            raise ValueError(f"GPIO type ({kind}) needs at least {self.d_index + 1} gains")
        roots = np.roots(np.concatenate(([1.0], self.gains)))
        if not np.all(roots.real < 0):
            raise ValueError(f"GPIO gains {self.gains} are not Hurwitz (poles {roots})")
        self.name = name
        self._h_index = 1 if kind == 12 else 0
        self.x = np.zeros(self.n)
        self.initialized = False

    def reset(self, initial=None) -> None:
        """Set the observer state (default zeros); Remark 8: measured X1 (and X2) removes the transient."""
        self.x = np.zeros(self.n)
        if initial is not None:
            init = np.asarray(initial, dtype=float)
            self.x[: init.size] = init
        self.initialized = True

    def update(self, measurement: float, input: float, dt_s: float) -> np.ndarray:
        """Advance to the new measurement of X1; ``input`` is h over the elapsed interval."""
        if not self.initialized:
            self.reset([measurement])
            return self.x
        phi, gamma, ell = _gpio_design(self.n, self._h_index, self.gains, _dt_key(dt_s))
        xm = phi @ self.x + gamma * input
        self.x = xm + ell * (measurement - xm[0])
        return self.x

    @property
    def d_hat(self) -> float:
        return float(self.x[self.d_index])

    def d_hat_derivative(self, k: int) -> float:
        """k-th time derivative of the disturbance estimate (0 when beyond the observer's order)."""
        i = self.d_index + k
        return float(self.x[i]) if i < self.n else 0.0


class NonlinearDO:
    """First-order nonlinear disturbance observer, seed 000 eq. (46) as used in (48).

    Continuous form: d_hat = zeta + lambda X2, zeta' = -lambda zeta - lambda (lambda X2 + h), i.e.
    d_hat' = lambda (X2' - h - d_hat), a first-order low-pass of the model residual. Discretised
    with its pole mapped to exp(-lambda dt) and the residual over the step taken from the
    measurement increment: d_hat_k = a d_hat_(k-1) + (1 - a) ((X2_k - X2_(k-1))/dt - h).
    A ramp disturbance of slope c is lagged by c/lambda in steady state (Remark 7).
    Its derivative estimates are zero (the paper's BBS+DOs uses none).
    """

    def __init__(self, lam: float, name: str = ""):
        if not lam > 0:
            raise ValueError("DO gain lambda must be positive")
        self.lam = float(lam)
        self.name = name
        self.reset()

    def reset(self, initial=None, d_hat: float = 0.0) -> None:
        self.d = float(d_hat)
        self.x2_prev = None if initial is None else float(np.atleast_1d(initial)[0])

    @property
    def initialized(self) -> bool:
        return self.x2_prev is not None

    def update(self, measurement: float, input: float, dt_s: float) -> float:
        """``measurement`` is X2 (the velocity or rate whose derivative carries d)."""
        if self.x2_prev is None:
            self.x2_prev = float(measurement)
            return self.d
        a = math.exp(-self.lam * dt_s)
        residual = (measurement - self.x2_prev) / dt_s - input
        self.d = a * self.d + (1.0 - a) * residual
        self.x2_prev = float(measurement)
        return self.d

    @property
    def d_hat(self) -> float:
        return self.d

    def d_hat_derivative(self, k: int) -> float:
        return self.d if k == 0 else 0.0


class GPIOBank:
    """Several GPIOs advanced together as one block-diagonal linear system (same maths, one
    matrix product instead of one per observer). The member GPIOs' ``x`` are views into the
    bank's state, so their ``d_hat``/``d_hat_derivative`` stay valid."""

    def __init__(self, observers: list[GPIO]):
        self.observers = observers
        sizes = [ob.n for ob in observers]
        self._starts = np.cumsum([0] + sizes[:-1])
        self.x = np.zeros(sum(sizes))
        self._attach()
        self._dt = None
        self._designs: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # load the compiled step now, not in the first control cycle
        m = len(observers)
        _bank_step(np.zeros((self.x.size, self.x.size)), np.zeros((self.x.size, m)), np.zeros((self.x.size, m)),
                   self._starts, np.zeros(self.x.size), np.zeros(m), np.zeros(m))

    def _attach(self) -> None:
        for ob, s in zip(self.observers, self._starts):
            ob.x = self.x[s : s + ob.n]

    def reset(self, initials) -> None:
        """``initials[i]`` initialises observer i (None: zeros)."""
        for ob, init in zip(self.observers, initials):
            ob.reset(init)
        self.x[:] = np.concatenate([ob.x for ob in self.observers])
        self._attach()

    def _design(self, dt_s: float):
        key = _dt_key(dt_s)
        cached = self._designs.get(key)
        if cached is not None:  # real-time steps jitter between a few telemetry-stamp values
            self._dt, (self._phi, self._gam, self._ell) = dt_s, cached
            return
        n = self.x.size
        phi = np.zeros((n, n))
        gam = np.zeros((n, len(self.observers)))
        ell = np.zeros((n, len(self.observers)))
        for i, (ob, s) in enumerate(zip(self.observers, self._starts)):
            p, g, l_ = _gpio_design(ob.n, ob._h_index, ob.gains, key)
            phi[s : s + ob.n, s : s + ob.n] = p
            gam[s : s + ob.n, i] = g
            ell[s : s + ob.n, i] = l_
        if len(self._designs) < 64:
            self._designs[key] = (phi, gam, ell)
        self._dt, self._phi, self._gam, self._ell = dt_s, phi, gam, ell

    def update(self, measurements, inputs, dt_s: float) -> np.ndarray:
        if dt_s != self._dt:
            self._design(dt_s)
        _bank_step(self._phi, self._gam, self._ell, self._starts, self.x,
                   np.asarray(measurements, dtype=float), np.asarray(inputs, dtype=float))
        return self.x


@njit(cache=True)
def _bank_step(phi, gam, ell, starts, x, meas, inputs):
    """x <- x- + L (y - x-[starts]) with x- = Phi x + Gamma h, in place (compiled: the bank is
    small, and three numpy products cost more in call overhead than in arithmetic)."""
    n, m = x.size, meas.size
    xm = phi @ x + gam @ inputs
    innov = np.empty(m)
    for j in range(m):
        innov[j] = meas[j] - xm[starts[j]]
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += ell[i, j] * innov[j]
        x[i] = xm[i] + acc
