"""Vertical wind gust of seed 002 (Martini, Leonard, Abba 2010, Sec. 5), through the induced velocity.

    v_raf(t) = v_gm sin(2.1 (t - t_d))  for t_d <= t <= t_d + 5 s, else 0   (t_d = 28 s)
2.1 rad/s = 2 pi V / Lu with V = 0.5 m/s (climb speed) and Lu = 1.5 m (gust length); v_gm = 0.3 m/s
(average gust) or 0.5 m/s. Positive v_raf points down, as the induced velocity (eqs. 5-7): the
VARIO plant adds it to v_i (``induced_velocity_m_s``). As the paper, the gust stops abruptly at 33 s.

Plants without an inflow model (seed 000's) consume it through ``__call__`` as the body-z force of
the same gust on the VARIO hover rotor, dT = k_v W v_raf (``thrust_loss_n_per_m_s``): the force
interface (Fd1..3, tau_d1..3) of ``sitl.disturbances``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class InducedVelocityGust:
    v_gm_m_s: float = 0.3
    t_d_s: float = 28.0
    duration_s: float = 5.0
    omega_rad_s: float = 2.1
    thrust_loss_n_per_m_s: float = 22.06  # VARIO hover k_v W = 0.1697 N s/m * 130 rad/s

    def induced_velocity_m_s(self, t_s: float) -> float:
        """v_raf(t) [m/s], positive down."""
        if self.t_d_s <= t_s <= self.t_d_s + self.duration_s:
            return self.v_gm_m_s * math.sin(self.omega_rad_s * (t_s - self.t_d_s))
        return 0.0

    def __call__(self, t_s: float) -> tuple[float, float, float, float, float, float]:
        """(Fd1, Fd2, Fd3, taud1, taud2, taud3): the gust's thrust loss as a body-z force (down)."""
        return (0.0, 0.0, self.thrust_loss_n_per_m_s * self.induced_velocity_m_s(t_s), 0.0, 0.0, 0.0)
