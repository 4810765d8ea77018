"""Second-order command filter (Farrell, Polycarpou, Sharma, Dong 2009, "Command filtered
backstepping", IEEE TAC 54(6)), the filter cited by Zou & Huo 2016, Remark 2 (their ref. [33]):

    x1' = x2,   x2' = -2 zeta omega_n x2 - omega_n^2 (x1 - x_c)

x1 follows the raw command x_c and x2 ~ x_c' is the derivative the backstepping step needs.
Discretisation: exact for x_c held over the step (matrix exponential), with the newest command
(the sample at the end of the step), so the derivative lags by the filter only, not by a sample.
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
        self.reset()

    def reset(self) -> None:
        self._x1: np.ndarray | None = None
        self._x2: np.ndarray | None = None

    def update(self, x_c, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        xc = np.asarray(x_c, dtype=float)
        if self._x1 is None or dt_s <= 0.0:
            if self._x1 is None:
                self._x1, self._x2 = xc.copy(), np.zeros_like(xc)
            return self._x1.copy(), self._x2.copy()
        phi, gam = _discrete(self.omega_n, self.zeta, round(float(dt_s), 9))
        x1 = phi[0, 0] * self._x1 + phi[0, 1] * self._x2 + gam[0] * xc
        x2 = phi[1, 0] * self._x1 + phi[1, 1] * self._x2 + gam[1] * xc
        self._x1, self._x2 = x1, x2
        return x1.copy(), x2.copy()
