"""Han's nonlinear extended state observer (ESO) with fal(), seed 002 eqs. (16)-(23).

Channel model: y^(n-1) = f + b u, with the total disturbance f as the extra state (eq. 15, 21):
states [y, y', ..., y^(n-2), f]; n = 5 for the position axes (relative degree 4 after the dynamic
extension, eq. 22) and n = 3 for yaw (eq. 23). Han (1999): each state is corrected by L_i g(e),
g(e) = fal(e, alpha, delta) (eq. 19), e = y - y_hat.

Discretisation (stated; continuous ESO at 50 rad/s is beyond plain Euler's accuracy at 0.02 s):
- prediction: the integrator chain is advanced exactly over dt with the input held (ZOH);
- correction: x+ = x- + L g(e-) with the filter gain L placing all discrete error poles at
  z = exp(-omega_o dt), i.e. the continuous poles of the bandwidth-parameterised ESO (Gao 2003:
  s^n + L1 s^(n-1) + ... = (s + omega_o)^n) mapped exactly, for any dt (shared design with the GPIO,
  ``heliflight.control.observers``);
- fal is normalised, g(e) = delta^(1-alpha) fal(e, alpha, delta): inside |e| <= delta it is the
  identity (the linear ESO above, whose stability at every dt is exact), outside it grows as
  |e|^alpha, which lowers the gain for large errors and limits the observer's peaking (Han's purpose).
"""
from __future__ import annotations

import math

import numpy as np
from heliflight.jit import njit

from heliflight.control.observers import _dt_key, _gpio_design


def fal(e: float, alpha: float, delta: float) -> float:
    """Han's fal: |e|^alpha sign(e) for |e| > delta, e / delta^(1-alpha) inside (eq. 19)."""
    if abs(e) > delta:
        return math.copysign(abs(e) ** alpha, e)
    return e / delta ** (1.0 - alpha)


class NonlinearESO:
    """ESO of order ``n`` (states y..y^(n-2), f) with bandwidth ``omega_o`` [rad/s] and gain ``b``."""

    def __init__(self, n: int, omega_o_rad_s: float, alpha: float = 0.5, delta: float = 0.1, b: float = 1.0,
                 name: str = ""):
        if n < 2:
            raise ValueError("ESO order must be at least 2")
        if not (omega_o_rad_s > 0 and 0 < alpha <= 1 and delta > 0):
            raise ValueError("ESO needs omega_o > 0, 0 < alpha <= 1, delta > 0")
        self.n = n
        self.omega_o = float(omega_o_rad_s)
        self.alpha = float(alpha)
        self.delta = float(delta)
        self.b = float(b)
        self.name = name
        # (s + w)^n = s^n + sum_k C(n, k) w^k s^(n-k)
        self.gains = tuple(math.comb(n, k) * self.omega_o**k for k in range(1, n + 1))
        self._scale = self.delta ** (1.0 - self.alpha)
        self.x = np.zeros(n)
        self.initialized = False
        self._dt: float | None = None
        z = np.zeros(n)  # load the compiled step now, not in the first control cycle
        _eso_step(np.zeros((n, n)), z, z, z, z, 0.0, 0.0, 0.0, self._scale, self.alpha, self.delta)

    def reset(self, initial=None) -> None:
        """Set the states (default zeros), e.g. y and y' measured, f = 0."""
        self.x = np.zeros(self.n)
        if initial is not None:
            init = np.asarray(initial, dtype=float)
            self.x[: init.size] = init
        self.initialized = True

    def g(self, e: float) -> float:
        return self._scale * fal(e, self.alpha, self.delta)

    def update(self, measurement: float, input: float, dt_s: float, known_accel: float = 0.0) -> np.ndarray:
        """Advance to the new measurement of y; ``input`` is u applied over the elapsed interval.

        ``known_accel`` (n >= 4 only) is a known term of y'' held over the interval (model-assisted
        ESO, Han 1999 / Gao: x2' = x3 + a): it keeps modelled couplings out of the estimated f."""
        if not self.initialized:
            self.reset([measurement])
            return self.x
        if dt_s != self._dt:  # the design of the last step size is kept (real-time steps jitter)
            key = _dt_key(dt_s)
            self._dt = dt_s
            # writable copies: the compiled step is specialised (and warmed up) for those
            self._phi, self._gamma, self._ell = (a.copy() for a in _gpio_design(self.n, self.n - 2, self.gains, key))
            self._gamma_accel = _gpio_design(self.n, 1, self.gains, key)[1].copy()
        self.x = _eso_step(self._phi, self._gamma, self._gamma_accel, self._ell, self.x, float(measurement),
                           self.b * input, float(known_accel), self._scale, self.alpha, self.delta)
        return self.x

    @property
    def f_hat(self) -> float:
        """Estimated total disturbance f (the extended state)."""
        return float(self.x[-1])

    def derivative(self, k: int) -> float:
        """Estimate of y^(k), k = 0..n-2."""
        return float(self.x[k])


@njit(cache=True)
def _eso_step(phi, gamma, gamma_accel, ell, x, measurement, bu, known_accel, scale, alpha, delta):
    """One ESO step (compiled; the operations of the prediction and fal-correction above)."""
    n = x.size
    xm = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += phi[i, j] * x[j]
        xm[i] = acc + gamma[i] * bu
    if known_accel != 0.0:
        for i in range(n):
            xm[i] = xm[i] + gamma_accel[i] * known_accel
    e = measurement - xm[0]
    if abs(e) > delta:
        g = scale * math.copysign(abs(e) ** alpha, e)
    else:
        g = scale * (e / delta ** (1.0 - alpha))
    for i in range(n):
        xm[i] = xm[i] + ell[i] * g
    return xm
