"""Disturbance profiles as reusable time functions.

``Wang2019Disturbance``: the six external disturbances of seed 000, Sec. 4 (applied from
t = 20 s): body forces Fd = [Fd1, Fd2, Fd3] (N) and torques tau_d = [taud1, taud2, taud3] (N m).
The plant maps them as dV = R Fd / m and dOmega = J^-1 tau_d (eq. 7).
The garbled parabolic/trapezoid/ramp definitions were read as below; each reading is continuous
where the paper's figures are (checked in tests) except the ramp, which resets every period.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


def _zero(t_s: float) -> float:
    return 0.0


@dataclass(frozen=True)
class Wang2019Disturbance:
    t_start_s: float = 20.0
    t1_s: float = 60.0  # parabolic force period
    t2_s: float = 60.0  # trapezoid torque period
    t3_s: float = 30.0  # ramp torque period
    scale: float = 1.0

    def fd1_n(self, t: float) -> float:
        """Fd1 = 5 sin(pi (t-20)/20) N."""
        return 5.0 * math.sin(math.pi * (t - self.t_start_s) / 20.0)

    def fd2_n(self, t: float) -> float:
        """Fd2 = -2 sin(pi (t-20)/15) N."""
        return -2.0 * math.sin(math.pi * (t - self.t_start_s) / 15.0)

    def fd3_n(self, t: float) -> float:
        """Periodic parabola, period T1: -(0.02 (tau - T1/4)^2 - 4.5) then 0.02 (tau - 3T1/4)^2 - 4.5."""
        tau = (t - self.t_start_s) % self.t1_s
        if tau < 0.5 * self.t1_s:
            return -(0.02 * (tau - 0.25 * self.t1_s) ** 2 - 4.5)
        return 0.02 * (tau - 0.75 * self.t1_s) ** 2 - 4.5

    def taud1_nm(self, t: float) -> float:
        """Periodic trapezoid, period T2: slopes 0.1 N m/s between plateaus +1 and -1 N m."""
        T = self.t2_s
        tau = (t - self.t_start_s) % T
        if tau < T / 6:
            return 0.1 * tau
        if tau < T / 3:
            return 1.0
        if tau < 2 * T / 3:
            return -0.1 * (tau - T / 2)
        if tau < 5 * T / 6:
            return -1.0
        return 0.1 * (tau - T)

    def taud2_nm(self, t: float) -> float:
        """Periodic ramp, period T3: 0.2 (t - 20 - k T3) for the first 2/3 of each period, else 0."""
        tau = (t - self.t_start_s) % self.t3_s
        return 0.2 * tau if tau < 2.0 * self.t3_s / 3.0 else 0.0

    def taud3_nm(self, t: float) -> float:
        """taud3 = sin(pi (t-20)/10) N m."""
        return math.sin(math.pi * (t - self.t_start_s) / 10.0)

    def __call__(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(Fd1, Fd2, Fd3, taud1, taud2, taud3) at time t; zero before ``t_start_s``."""
        if t < self.t_start_s:
            return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        s = self.scale
        return (
            s * self.fd1_n(t),
            s * self.fd2_n(t),
            s * self.fd3_n(t),
            s * self.taud1_nm(t),
            s * self.taud2_nm(t),
            s * self.taud3_nm(t),
        )


@dataclass(frozen=True)
class NoDisturbance:
    def __call__(self, t: float) -> tuple[float, float, float, float, float, float]:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


DISTURBANCES = {"wang2019": Wang2019Disturbance, "none": NoDisturbance}


class DisturbanceCache:
    """Evaluates a disturbance function once per distinct time (RK4 asks twice at t + h/2)."""

    def __init__(self, fn):
        self.fn = fn
        self._t = math.nan
        self._d = (0.0,) * 6

    def __call__(self, t: float):
        """(Fd[3], tau_d[3]) at t, or None without a disturbance."""
        if self.fn is None:
            return None
        if t != self._t:
            self._t = t
            self._d = tuple(self.fn(t))
        return self._d
