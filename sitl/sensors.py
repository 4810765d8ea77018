"""Sensor / estimator output model: what the autopilot's EKF reports, noisy and delayed.

Two views of the same noisy estimate:
- ``sample(...)`` -> the estimate the autopilot's own controllers use (gyro and EKF output, no
  extra delay: a real autopilot runs its rate loop on the raw gyro and an output predictor);
- ``telemetry(...)`` -> the same estimate delayed by ``latency_s`` (EKF + link latency as seen by
  an offboard computer; 10-110 ms on real links).
Noise defaults follow published EKF tuning: gyro 0.015 rad/s (ArduPilot EK3_GYRO_P_NSE), RTK-class
position 0.02 m ("gnss" option: 0.5 m, plain GNSS). Position error is a first-order Gauss-Markov
process (an EKF's output error is slow, not white). Every random draw uses the given Generator.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from heliflight.frames import wrap_pi

NOISE_LEVELS = ("default", "none", "gnss")


@dataclass(frozen=True)
class NoiseParams:
    gyro_rad_s: float = 0.015
    att_rad: float = 0.002
    pos_m: float = 0.02
    pos_tau_s: float = 2.0
    vel_m_s: float = 0.02
    accel_m_s2: float = 0.05

    @classmethod
    def from_sitl(cls, s, level: str) -> "NoiseParams":
        if level not in NOISE_LEVELS:
            raise ValueError(f"noise must be one of {list(NOISE_LEVELS)}, got {level!r}")
        if level == "none":
            return cls(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
        d = cls()
        gnss = level == "gnss"
        return cls(
            gyro_rad_s=float(s.get("gyro_noise_rad_s", d.gyro_rad_s)),
            att_rad=float(s.get("att_noise_rad", d.att_rad)),
            pos_m=float(s.get("pos_noise_gnss_m", 0.5) if gnss else s.get("pos_noise_m", d.pos_m)),
            pos_tau_s=float(s.get("pos_noise_tau_s", d.pos_tau_s)),
            vel_m_s=float(s.get("vel_noise_gnss_m_s", 0.1) if gnss else s.get("vel_noise_m_s", d.vel_m_s)),
            accel_m_s2=float(s.get("accel_noise_m_s2", d.accel_m_s2)),
        )


@dataclass(frozen=True)
class Sample:
    """One estimator output; arrays are plain lists (hot path)."""

    t_us: int
    pos_ned_m: list
    vel_ned_m_s: list
    euler_rad: list
    rates_frd_rad_s: list
    accel_frd_m_s2: list  # specific force, body FRD (HIGHRES_IMU)


class SensorModel:
    def __init__(self, noise: NoiseParams, latency_s: float, dt_s: float, rng: np.random.Generator):
        if not 0.0 <= latency_s <= 1.0:
            raise ValueError(f"latency_s must be in [0, 1] s, got {latency_s}")
        self.noise = noise
        self.rng = rng
        self.dt_s = dt_s
        self.latency_s = latency_s
        self._gm_a = math.exp(-dt_s / noise.pos_tau_s)
        self._gm_b = noise.pos_m * math.sqrt(1.0 - self._gm_a**2)
        self._pos_err = [float(v) for v in rng.normal(0.0, 1.0, 3) * noise.pos_m] if noise.pos_m > 0 else [0.0] * 3
        self._delay = deque()
        self._n_delay = int(round(latency_s / dt_s))
        self.latest: Sample | None = None

    def sample(self, t_us: int, rigid12, accel_frd_m_s2) -> Sample:
        n = self.noise
        x = [float(v) for v in rigid12]
        if n.pos_m > 0:
            w = self.rng.normal(0.0, 1.0, 3)
            self._pos_err = [self._gm_a * e + self._gm_b * wi for e, wi in zip(self._pos_err, w)]
        z = self.rng.normal(0.0, 1.0, 12) if (n.gyro_rad_s or n.att_rad or n.vel_m_s or n.accel_m_s2) else np.zeros(12)
        s = Sample(
            t_us=t_us,
            pos_ned_m=[x[i] + self._pos_err[i] for i in range(3)],
            vel_ned_m_s=[x[3 + i] + n.vel_m_s * z[i] for i in range(3)],
            euler_rad=[x[6] + n.att_rad * z[3], x[7] + n.att_rad * z[4], wrap_pi(x[8] + n.att_rad * z[5])],
            rates_frd_rad_s=[x[9 + i] + n.gyro_rad_s * z[6 + i] for i in range(3)],
            accel_frd_m_s2=[float(accel_frd_m_s2[i]) + n.accel_m_s2 * z[9 + i] for i in range(3)],
        )
        self._delay.append(s)
        while len(self._delay) > self._n_delay + 1:
            self._delay.popleft()
        self.latest = s
        return s

    def telemetry(self) -> Sample | None:
        """The estimate as an offboard computer sees it now (``latency_s`` old)."""
        return self._delay[0] if self._delay else None
