"""Swashplate and tail mixing: u_rad = [dcol, dlon, dlat, dped] <-> servo outputs. PURE, no I/O.

Conventions (the SITL <-> bridge contract):
- ``u_rad`` are blade-pitch deviations from hover trim. Collective pitch = trim + deg(dcol)
  clamped to ``collective_deg`` [min, max]; cyclic lon/lat each clamped to +-``cyclic_max_deg``;
  tail pitch = trim + deg(dped) clamped to ``tail_deg`` [min, max].
- Normalised pilot-style inputs as ArduPilot's AP_MotorsHeli_Swash uses them: roll = lat /
  cyclic_max and pitch = lon / cyclic_max in [-1, 1] (positive dlat rolls right, positive dlon
  pitches nose up, seed 000 eq. (6) B signs), collective c in [0, 1] linear over collective_deg
  min..max (= the SET_ATTITUDE_TARGET thrust 0..1, ``thrust01``).
- Swash servo s_i = 2 (0.45 (R_i roll + P_i pitch) + C_i c + O_i) - 1, factors of
  AP_MotorsHeli_Swash::calculate_roll_pitch_collective_factors (H3-120: R = [.866, -.866, 0],
  P = [.5, .5, -1]; H3-140: R = [1, -1, 0], P = [1, 1, -1]; H1: servo1 roll, servo2 pitch, both
  offset O = 0.5, servo3 collective); servo1 left, servo2 right, servo3 rear.
  Tail servo: tail pitch min..max -> -1..1. A reversed servo negates its normalised value.
- PWM: trim + n (max - trim) for n >= 0, trim + n (trim - min) for n < 0 (SRV_Channel style).
- PX4 actuator level: MAV_CMD_DO_SET_ACTUATOR param1..4 = ``servo_norm`` (swash1, swash2,
  swash3, tail); SET_ACTUATOR_CONTROL_TARGET group 0 controls = [roll, pitch, yaw, thrust01]
  with yaw the tail norm (before reversal).
Servo-level clipping is exact: ``u_applied_rad`` is the input the clipped servos realise.
"""
from __future__ import annotations

import math
import functools
from dataclasses import dataclass

import numpy as np

SERVOS = ("swash1", "swash2", "swash3", "tail")

# (roll factor, pitch factor, collective factor, offset) per swash servo, AP_MotorsHeli_Swash
_SWASH_FACTORS = {
    "H3-120": ((0.866025, 0.5, 1.0, 0.0), (-0.866025, 0.5, 1.0, 0.0), (0.0, -1.0, 1.0, 0.0)),
    "H3-140": ((1.0, 1.0, 1.0, 0.0), (-1.0, 1.0, 1.0, 0.0), (0.0, -1.0, 1.0, 0.0)),
    "H1": ((1.0, 0.0, 0.0, 0.5), (0.0, 1.0, 0.0, 0.5), (0.0, 0.0, 1.0, 0.0)),
}
_CYCLIC_SCALE = 0.45  # AP_MotorsHeli_Swash::get_servo_out
_EPS = 1e-9


@dataclass(frozen=True)
class MixResult:
    pwm_us: dict[int, int]  # channel number -> PWM
    servo_norm: np.ndarray  # (4,) swash1, swash2, swash3, tail in [-1, 1] (after reversal)
    saturated: tuple[bool, bool, bool, bool]  # col, lon, lat, ped: a clamp changed this input
    u_applied_rad: np.ndarray  # (4,) input realised after every clamp (observer anti-windup)


@dataclass(frozen=True)
class ActuatorMap:
    swashplate: str
    col_min_deg: float
    col_max_deg: float
    col_trim_deg: float
    cyclic_max_deg: float
    tail_min_deg: float
    tail_max_deg: float
    tail_trim_deg: float
    pwm_min_us: int
    pwm_max_us: int
    pwm_trim_us: int
    channels: tuple[int, int, int, int]  # swash1, swash2, swash3, tail
    reversed: tuple[bool, bool, bool, bool]

    def __post_init__(self):
        if self.swashplate not in _SWASH_FACTORS:
            raise ValueError(f"unknown swashplate '{self.swashplate}'; available: {sorted(_SWASH_FACTORS)}")
        if not self.col_min_deg < self.col_max_deg or not self.tail_min_deg < self.tail_max_deg:
            raise ValueError("collective/tail pitch range: min must be below max")
        if not self.pwm_min_us < self.pwm_trim_us < self.pwm_max_us:
            raise ValueError("servo_pwm_us: need min < trim < max")
        if len(set(self.channels)) != 4:
            raise ValueError(f"actuator channels must be distinct, got {self.channels}")

    @classmethod
    def from_profile(cls, profile) -> "ActuatorMap":
        a = profile.actuators
        if a is None:
            from heliflight.profile import ProfileError

            raise ProfileError(f"{profile.source_path}: actuator-level output needs an 'actuators' section")
        return cls(
            swashplate=a.swashplate,
            col_min_deg=a.collective_deg.min, col_max_deg=a.collective_deg.max, col_trim_deg=a.collective_deg.trim,
            cyclic_max_deg=a.cyclic_max_deg,
            tail_min_deg=a.tail_deg.min, tail_max_deg=a.tail_deg.max, tail_trim_deg=a.tail_deg.trim,
            pwm_min_us=a.servo_pwm_us.min, pwm_max_us=a.servo_pwm_us.max, pwm_trim_us=a.servo_pwm_us.trim,
            channels=tuple(a.channels[k] for k in SERVOS),
            reversed=tuple(a.reversed[k] for k in SERVOS),
        )

    # -- collective <-> thrust 0..1 ------------------------------------------------------------

    def thrust01_from_dcol(self, dcol_rad: float) -> float:
        """Collective 0..1 (linear over collective_deg min..max) of a deviation from trim."""
        deg = min(max(self.col_trim_deg + math.degrees(dcol_rad), self.col_min_deg), self.col_max_deg)
        return (deg - self.col_min_deg) / (self.col_max_deg - self.col_min_deg)

    def dcol_from_thrust01(self, thrust01: float) -> float:
        """Deviation from trim (rad) of a collective 0..1; input clamped to [0, 1]."""
        c = min(max(float(thrust01), 0.0), 1.0)
        return math.radians(self.col_min_deg + c * (self.col_max_deg - self.col_min_deg) - self.col_trim_deg)

    # -- normalised inputs [roll, pitch, c, tail] <-> u ----------------------------------------

    def _tail_norm(self, tail_deg: float) -> float:
        return 2.0 * (tail_deg - self.tail_min_deg) / (self.tail_max_deg - self.tail_min_deg) - 1.0

    def _tail_deg(self, norm: float) -> float:
        return self.tail_min_deg + 0.5 * (norm + 1.0) * (self.tail_max_deg - self.tail_min_deg)

    def _clamped_norms(self, u_rad) -> tuple[np.ndarray, list[bool]]:
        """[roll, pitch, c, tail_norm] after the pitch-angle clamps, and which input clamped."""
        dcol, dlon, dlat, dped = (float(v) for v in u_rad)
        col = self.col_trim_deg + math.degrees(dcol)
        lon, lat = math.degrees(dlon), math.degrees(dlat)
        tail = self.tail_trim_deg + math.degrees(dped)
        cm = self.cyclic_max_deg
        col_c = min(max(col, self.col_min_deg), self.col_max_deg)
        lon_c, lat_c = min(max(lon, -cm), cm), min(max(lat, -cm), cm)
        tail_c = min(max(tail, self.tail_min_deg), self.tail_max_deg)
        sat = [col_c != col, lon_c != lon, lat_c != lat, tail_c != tail]
        c = (col_c - self.col_min_deg) / (self.col_max_deg - self.col_min_deg)
        return np.array([lat_c / cm, lon_c / cm, c, self._tail_norm(tail_c)]), sat

    def _u_from_norms(self, roll: float, pitch: float, c: float, tail_norm: float) -> np.ndarray:
        col = self.col_min_deg + c * (self.col_max_deg - self.col_min_deg)
        return np.array([
            math.radians(col - self.col_trim_deg),
            math.radians(pitch * self.cyclic_max_deg),
            math.radians(roll * self.cyclic_max_deg),
            math.radians(self._tail_deg(tail_norm) - self.tail_trim_deg),
        ])

    @functools.cached_property
    def _swash(self) -> tuple[np.ndarray, np.ndarray]:
        """(M, o): unreversed swash servo norms s = M [roll, pitch, c] + o (fixed geometry: built once)."""
        f = np.array(_SWASH_FACTORS[self.swashplate])
        m = np.column_stack((2 * _CYCLIC_SCALE * f[:, 0], 2 * _CYCLIC_SCALE * f[:, 1], 2 * f[:, 2]))
        return m, 2 * f[:, 3] - 1.0

    @functools.cached_property
    def _swash_inverse(self) -> np.ndarray:
        """M^-1 (every swash type's M is invertible): [roll, pitch, c] = M^-1 (s - o)."""
        return np.linalg.inv(self._swash[0])

    @functools.cached_property
    def _signs(self) -> np.ndarray:
        return np.array([-1.0 if r else 1.0 for r in self.reversed])

    # -- mixing --------------------------------------------------------------------------------

    def servo_norm_of(self, u_rad) -> tuple[np.ndarray, list[bool]]:
        """Servo norms (unclipped, after reversal) and the pitch-clamp flags."""
        n, sat = self._clamped_norms(u_rad)
        m, o = self._swash
        s = np.concatenate((m @ n[:3] + o, [n[3]])) * self._signs
        return s, sat

    def mix(self, u_rad) -> MixResult:
        """u_rad -> PWM per channel, servo norms, saturation flags and the realised input."""
        u = np.asarray(u_rad, dtype=float)
        if u.shape != (4,) or not np.all(np.isfinite(u)):
            raise ValueError(f"mix needs 4 finite inputs [dcol, dlon, dlat, dped], got {u_rad!r}")
        s, sat = self.servo_norm_of(u)
        s_clip = np.clip(s, -1.0, 1.0)
        applied = self.servo_norm_to_u(s_clip)
        clamped = self._u_from_norms(*self._clamped_norms(u)[0])
        saturated = tuple(bool(sat[i] or abs(applied[i] - clamped[i]) > 1e-7) for i in range(4))
        pwm = {ch: self._pwm(v) for ch, v in zip(self.channels, s_clip)}
        return MixResult(pwm_us=pwm, servo_norm=s_clip, saturated=saturated, u_applied_rad=applied)

    def _pwm(self, norm: float) -> int:
        span = (self.pwm_max_us - self.pwm_trim_us) if norm >= 0 else (self.pwm_trim_us - self.pwm_min_us)
        return int(round(self.pwm_trim_us + norm * span))

    def _norm_from_pwm(self, pwm: float) -> float:
        d = float(pwm) - self.pwm_trim_us
        span = (self.pwm_max_us - self.pwm_trim_us) if d >= 0 else (self.pwm_trim_us - self.pwm_min_us)
        return min(max(d / span, -1.0), 1.0)

    # -- inverses (SITL side) ------------------------------------------------------------------

    def servo_norm_to_u(self, servo_norm) -> np.ndarray:
        """Servo norms (swash1, swash2, swash3, tail; after reversal, clipped to [-1, 1]) -> u_rad.

        The swash solve is exact for servo norms a valid input produced; others are realised by the
        least-squares inverse with the pitch clamps applied (what a swashplate would do).
        """
        s = np.clip(np.asarray(servo_norm, dtype=float), -1.0, 1.0) * self._signs
        roll, pitch, c = (self._swash_inverse @ (s[:3] - self._swash[1])).tolist()
        roll, pitch = min(max(roll, -1.0), 1.0), min(max(pitch, -1.0), 1.0)
        c = min(max(c, 0.0), 1.0)
        return self._u_from_norms(roll, pitch, c, float(s[3]))

    def unmix_pwm(self, pwm_us: dict) -> np.ndarray:
        """PWM per channel (the profile's four channels) -> u_rad; inverse of ``mix`` inside limits."""
        try:
            norms = [self._norm_from_pwm(pwm_us[ch]) for ch in self.channels]
        except KeyError as exc:
            raise ValueError(f"unmix_pwm needs PWM on channels {self.channels}, missing {exc}") from None
        return self.servo_norm_to_u(norms)

    def servo_norms_from_firmware_pwm(self, pwm_us) -> np.ndarray:
        """ArduPilot heli servo outputs (PWM per channel) -> servo norms (after reversal), as the
        firmware writes them: swash servos SERVOn_TRIM +- 500 s (AP_MotorsHeli_Swash::rc_write through
        set_output_pwm_trimmed), the tail over its MIN/TRIM/MAX (rc_write_angle). Same as ``mix``'s
        PWM for servo_pwm_us symmetric about trim."""
        sw = [min(max((float(pwm_us[ch]) - self.pwm_trim_us) / 500.0, -1.0), 1.0) for ch in self.channels[:3]]
        return np.array(sw + [self._norm_from_pwm(pwm_us[self.channels[3]])])

    def controls_to_u(self, controls) -> np.ndarray:
        """SET_ACTUATOR_CONTROL_TARGET group 0 [roll, pitch, yaw, thrust01] -> u_rad (clamped)."""
        roll, pitch, yaw, thrust = (float(v) for v in list(controls)[:4])
        cl = lambda v: min(max(v, -1.0), 1.0)  # noqa: E731
        return self._u_from_norms(cl(roll), cl(pitch), min(max(thrust, 0.0), 1.0), cl(yaw))

    def u_to_controls(self, u_rad) -> np.ndarray:
        """u_rad -> [roll, pitch, yaw, thrust01] after the pitch-angle clamps (bridge side)."""
        n, _ = self._clamped_norms(u_rad)
        return np.array([n[0], n[1], n[3], n[2]])
