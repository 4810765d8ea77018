"""Second-order command filter (Farrell, Polycarpou, Sharma, Dong 2009, "Command filtered
backstepping", IEEE TAC 54(6)), the filter cited by Zou & Huo 2016, Remark 2 (their ref. [33]):

    x1' = x2,   x2' = -2 zeta omega_n x2 - omega_n^2 (x1 - x_c)

x1 follows the raw command x_c and x2 ~ x_c' is the derivative the backstepping step needs.
Discretisation: exact for x_c held over the step (matrix exponential), with the newest command
(the sample at the end of the step), so the derivative lags by the filter only, not by a sample.
The step runs on Python floats (the commands are 2- and 3-vectors, for which numpy's per-call cost
exceeds the arithmetic).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg import expm


@lru_cache(maxsize=64)
def _discrete(omega_n: float, zeta: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[0.0, 1.0], [-omega_n * omega_n, -2.0 * zeta * omega_n]])
    b = np.array([0.0, omega_n * omega_n])
    # augmented exponential gives Phi and Gamma = int_0^dt e^{As} ds b in one go
    m = np.zeros((3, 3))
    m[:2, :2] = a
    m[:2, 2] = b
    e = expm(m * dt_s)
    return e[:2, :2].copy(), e[:2, 2].copy()


class CommandFilter:
    """Vector command filter; ``update(x_c, dt_s)`` returns (filtered x_c, derivative estimate)."""

    def __init__(self, omega_n_rad_s: float, zeta: float, name: str = ""):
        if not (omega_n_rad_s > 0 and zeta > 0):
            raise ValueError("command filter needs omega_n > 0 and zeta > 0")
        self.omega_n = float(omega_n_rad_s)
        self.zeta = float(zeta)
        self.name = name
        self._dt: float | None = None
        self.reset()

    def reset(self) -> None:
        self._x1: list[float] | None = None
        self._x2: list[float] | None = None

    def update(self, x_c, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        xc = [float(v) for v in x_c]
        if self._x1 is None or dt_s <= 0.0:
            if self._x1 is None:
                self._x1, self._x2 = xc, [0.0] * len(xc)
            return np.array(self._x1), np.array(self._x2)
        if dt_s != self._dt:  # the design of the last step size is kept (real-time steps jitter)
            phi, gam = _discrete(self.omega_n, self.zeta, round(float(dt_s), 9))
            self._dt = dt_s
            self._design = (*phi.ravel().tolist(), *gam.tolist())
        p00, p01, p10, p11, g0, g1 = self._design
        x1 = [p00 * a + p01 * b + g0 * c for a, b, c in zip(self._x1, self._x2, xc)]
        x2 = [p10 * a + p11 * b + g1 * c for a, b, c in zip(self._x1, self._x2, xc)]
        self._x1, self._x2 = x1, x2
        return np.array(x1), np.array(x2)
