"""Disturbance profiles carried over to another airframe at equal accelerations.

``ScaledDisturbance(base, force_scale, torque_scale)`` multiplies the forces (Fd1..3) and torques
(taud1..3) of a (Fd[3] N, tau_d[3] N m) profile separately: with force_scale = m / m_base and
torque_scale = J / J_base the plant sees the same Fd/m and J^-1 tau_d as the base airframe.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ScaledDisturbance:
    base: object
    force_scale: float
    torque_scale: float

    def __call__(self, t: float) -> tuple[float, float, float, float, float, float]:
        d = self.base(t)
        f, m = self.force_scale, self.torque_scale
        return (f * d[0], f * d[1], f * d[2], m * d[3], m * d[4], m * d[5])
