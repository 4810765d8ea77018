"""ArduPilot's JSON SITL interface, both directions (libraries/SITL/SIM_JSON.cpp, examples/JSON). PURE.

Firmware -> physics, one UDP datagram per physics step: little-endian ``uint16 magic, uint16
frame_rate, uint32 frame_count, uint16 pwm[16]`` (magic 18458) or ``pwm[32]`` (magic 29569).

Physics -> firmware, one JSON object per line. The firmware's reader is no JSON parser: it finds
each key with strstr and reads the value right after ``"key":`` (SIM_JSON.cpp parse_sensors,
``sscanf(p, "[%f, %f, %f]")``), so the text has no space after a colon. Keys: ``timestamp`` (s),
``imu.gyro`` (rad/s, body FRD), ``imu.accel_body`` (m/s^2, specific force, body FRD), ``position``
(m, NED from home), ``velocity`` (m/s, NED), ``attitude`` ([roll, pitch, yaw] rad, ZYX Euler).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
_PWM = {MAGIC_16: struct.Struct("<16H"), MAGIC_32: struct.Struct("<32H")}


@dataclass(frozen=True)
class ServoFrame:
    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]  # channel 1 is index 0

    def channel(self, n: int) -> int:
        """PWM of output channel ``n`` (1-based, as SERVOn_)."""
        return self.pwm_us[n - 1]


@dataclass(frozen=True)
class SensorReply:
    timestamp_s: float
    gyro_frd_rad_s: tuple[float, float, float]
    accel_frd_m_s2: tuple[float, float, float]
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]


class FrameError(ValueError):
    """A datagram that is not a servo frame of the JSON interface."""


def decode_servo_frame(data: bytes) -> ServoFrame:
    if len(data) < _HEADER.size:
        raise FrameError(f"servo frame of {len(data)} bytes is shorter than its header")
    magic, rate, count = _HEADER.unpack_from(data)
    pwm = _PWM.get(magic)
    if pwm is None:
        raise FrameError(f"servo frame magic {magic}, expected {MAGIC_16} (16 channels) or {MAGIC_32} (32)")
    if len(data) != _HEADER.size + pwm.size:
        raise FrameError(f"servo frame of {len(data)} bytes, magic {magic} needs {_HEADER.size + pwm.size}")
    return ServoFrame(rate, count, pwm.unpack_from(data, _HEADER.size))


def encode_servo_frame(frame: ServoFrame) -> bytes:
    """The firmware's side (for tests and replay)."""
    magic = MAGIC_16 if len(frame.pwm_us) == 16 else MAGIC_32
    return _HEADER.pack(magic, frame.frame_rate_hz, frame.frame_count) + _PWM[magic].pack(*frame.pwm_us)


def _vec(v) -> str:
    if not all(math.isfinite(float(c)) for c in v):
        raise ValueError(f"non-finite value {tuple(v)} in a sensor reply")
    return "[" + ",".join(f"{float(c):.9g}" for c in v) + "]"


def encode_sensors(r: SensorReply) -> bytes:
    """One line the firmware's reader accepts (no space after a colon; finite numbers only)."""
    return ('{"timestamp":%.9f,"imu":{"gyro":%s,"accel_body":%s},"position":%s,"attitude":%s,"velocity":%s}\n' % (
        r.timestamp_s, _vec(r.gyro_frd_rad_s), _vec(r.accel_frd_m_s2), _vec(r.position_ned_m),
        _vec(r.euler_rad), _vec(r.velocity_ned_m_s))).encode()
