"""The only place for frame conventions and conversions.

Convention: inertial NED, body FRD, ZYX Euler angles (roll phi, pitch theta, yaw psi),
R = Rz(psi) Ry(theta) Rx(phi) maps body vectors to NED (seed 000, Sec. 2.3).
Seed 001 uses an inertial z-up frame: convert with ``ned_from_zup``/``zup_from_ned``.
MAVLink quaternions are [w, x, y, z], body FRD -> NED (ATTITUDE_QUATERNION).
"""
from __future__ import annotations

import math

import numpy as np


def rotation_body_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """R(Theta) of seed 000, Sec. 2.3 (body FRD -> NED)."""
    sf, cf = math.sin(roll_rad), math.cos(roll_rad)
    st, ct = math.sin(pitch_rad), math.cos(pitch_rad)
    sp, cp = math.sin(yaw_rad), math.cos(yaw_rad)
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def euler_rates_matrix(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """H(Theta) of seed 000: Theta' = H(Theta) Omega (body rates -> Euler-angle rates)."""
    sf, cf = math.sin(roll_rad), math.cos(roll_rad)
    ct, tt = math.cos(pitch_rad), math.tan(pitch_rad)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """[w, x, y, z] of the ZYX rotation body -> NED (MAVLink order)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def euler_from_quaternion(q_wxyz) -> np.ndarray:
    """ZYX Euler angles [roll, pitch, yaw] from a [w, x, y, z] quaternion (body -> NED)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError("zero or non-finite quaternion")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


_ZUP = np.diag([1.0, -1.0, -1.0])


def ned_from_zup(vec_zup) -> np.ndarray:
    """Seed 001's inertial z-up (x fwd, y left, z up) -> NED: a rotation of pi about x."""
    return _ZUP @ np.asarray(vec_zup, dtype=float)


def zup_from_ned(vec_ned) -> np.ndarray:
    """NED -> seed 001's z-up frame (its own inverse)."""
    return _ZUP @ np.asarray(vec_ned, dtype=float)
