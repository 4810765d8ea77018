"""State estimate from the latest ATTITUDE(_QUATERNION) and LOCAL_POSITION_NED samples.

Each sample is checked before it is stored: non-finite or out-of-range values and timestamps
going backwards are rejected (counted, with the reason), so they can never reach a controller
or an output; the kept samples simply age, and the safety layer fails safe on staleness.
Ages are measured on the receiver's monotonic clock; the estimate's time (and the controller's
dt) comes from the autopilot's telemetry timestamps (time_boot_ms).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.frames import euler_from_quaternion
from heliflight.bridge.link import Attitude, AttitudeQuaternion, LocalPosition
from heliflight.types import StateEstimate


@dataclass(frozen=True)
class TelemetryRanges:
    """Plausibility limits of raw telemetry (values outside are sensor or link faults)."""

    max_abs_pos_m: float = 1.0e5
    max_speed_m_s: float = 150.0
    max_rate_rad_s: float = 35.0  # 2000 deg/s, a typical gyro range
    max_abs_angle_rad: float = 2.0 * math.pi


@dataclass
class _Sample:
    t_s: float  # telemetry time
    rx_s: float  # receive time, monotonic


class Estimator:
    """Keeps the latest valid attitude and position samples; builds ``StateEstimate``."""

    def __init__(self, ranges: TelemetryRanges = TelemetryRanges()):
        self.ranges = ranges
        self.rejected = 0
        self.last_rejection: str | None = None
        self._att: _Sample | None = None
        self._pos: _Sample | None = None
        self._euler = np.zeros(3)
        self._rates = np.zeros(3)
        self._p = np.zeros(3)
        self._v = np.zeros(3)

    def _reject(self, why: str) -> str:
        self.rejected += 1
        self.last_rejection = why
        return why

    def _check_time(self, prev: _Sample | None, t_s: float, what: str) -> str | None:
        if prev is not None and t_s < prev.t_s:
            return self._reject(f"{what} timestamp went backwards ({t_s:.3f} s < {prev.t_s:.3f} s)")
        return None

    def _check_attitude(self, euler, rates, what: str) -> str | None:
        vals = (*euler, *rates)
        if not all(math.isfinite(v) for v in vals):
            return self._reject(f"{what}: non-finite value {vals}")
        if max(abs(v) for v in euler) > self.ranges.max_abs_angle_rad:
            return self._reject(f"{what}: angle out of range {euler}")
        if max(abs(v) for v in rates) > self.ranges.max_rate_rad_s:
            return self._reject(f"{what}: body rate out of range {rates}")
        return None

    def on_attitude(self, msg: Attitude, rx_s: float) -> str | None:
        """Store an ATTITUDE sample; returns the rejection reason or None."""
        t = msg.time_boot_ms * 1e-3
        why = self._check_time(self._att, t, "ATTITUDE") or self._check_attitude(msg.euler_rad, msg.rates_frd_rad_s, "ATTITUDE")
        if why:
            return why
        self._att = _Sample(t, rx_s)
        self._euler = np.array(msg.euler_rad, dtype=float)
        self._rates = np.array(msg.rates_frd_rad_s, dtype=float)
        return None

    def on_attitude_quaternion(self, msg: AttitudeQuaternion, rx_s: float) -> str | None:
        t = msg.time_boot_ms * 1e-3
        why = self._check_time(self._att, t, "ATTITUDE_QUATERNION")
        if why:
            return why
        q = msg.q_wxyz
        if not all(math.isfinite(v) for v in q) or abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 0.05:
            return self._reject(f"ATTITUDE_QUATERNION: not a unit quaternion {q}")
        euler = tuple(euler_from_quaternion(q).tolist())
        why = self._check_attitude(euler, msg.rates_frd_rad_s, "ATTITUDE_QUATERNION")
        if why:
            return why
        self._att = _Sample(t, rx_s)
        self._euler = np.array(euler)
        self._rates = np.array(msg.rates_frd_rad_s, dtype=float)
        return None

    def on_local_position(self, msg: LocalPosition, rx_s: float) -> str | None:
        t = msg.time_boot_ms * 1e-3
        why = self._check_time(self._pos, t, "LOCAL_POSITION_NED")
        if why:
            return why
        vals = (*msg.pos_ned_m, *msg.vel_ned_m_s)
        if not all(math.isfinite(v) for v in vals):
            return self._reject(f"LOCAL_POSITION_NED: non-finite value {vals}")
        if max(abs(v) for v in msg.pos_ned_m) > self.ranges.max_abs_pos_m:
            return self._reject(f"LOCAL_POSITION_NED: position out of range {msg.pos_ned_m}")
        if math.sqrt(sum(v * v for v in msg.vel_ned_m_s)) > self.ranges.max_speed_m_s:
            return self._reject(f"LOCAL_POSITION_NED: velocity out of range {msg.vel_ned_m_s}")
        self._pos = _Sample(t, rx_s)
        self._p = np.array(msg.pos_ned_m, dtype=float)
        self._v = np.array(msg.vel_ned_m_s, dtype=float)
        return None

    # -- queries --
    @property
    def ready(self) -> bool:
        return self._att is not None and self._pos is not None

    @property
    def position_time_s(self) -> float:
        return self._pos.t_s if self._pos else math.nan

    def age_s(self, now_s: float) -> float:
        """Age of the older of the two latest samples (receiver clock); inf before both arrived."""
        if not self.ready:
            return math.inf
        return now_s - min(self._att.rx_s, self._pos.rx_s)

    def rx_time_s(self) -> float:
        """Receive time of the newer of the two latest samples (for telemetry-to-setpoint latency)."""
        return max(self._att.rx_s, self._pos.rx_s) if self.ready else math.nan

    def estimate(self) -> StateEstimate | None:
        """The estimate at the position sample's time; None until both kinds have arrived."""
        if not self.ready:
            return None
        return StateEstimate(self._pos.t_s, self._p.copy(), self._v.copy(), self._euler.copy(), self._rates.copy())
