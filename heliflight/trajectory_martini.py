"""Reference of the seed-002 gust case (Martini, Leonard, Abba 2010, Sec. 5, Fig. 2).

Fig. 2 ("desired trajectories") did not survive extraction; what the text fixes is that the
helicopter rises at V = 0.5 m/s while the gust acts (28-33 s; 2.1 = 2 pi V / Lu). Our reading:
smooth rest-to-rest moves (9th-order smoothstep, derivatives 1..4 zero at both ends, so the
reference is C4 as AFLC's 4th-order chain needs): x +2 m over 5-15 s, y +2 m over 10-20 s,
yaw +pi/6 over 5-15 s, and a climb of 4 m over 20-40 s whose peak rate 0.49 m/s falls at 30 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from heliflight.trajectory import Trajectory

# s(tau) = 126 tau^5 - 420 tau^6 + 540 tau^7 - 315 tau^8 + 70 tau^9
_SMOOTH = (0, 0, 0, 0, 0, 126, -420, 540, -315, 70)


def smoothstep_derivs(t: float, t0: float, t1: float, amplitude: float) -> list[float]:
    """Derivatives 0..4 of amplitude * s((t - t0) / (t1 - t0)) (0 before t0, amplitude after t1)."""
    if t <= t0:
        return [0.0] * 5
    if t >= t1:
        return [amplitude, 0.0, 0.0, 0.0, 0.0]
    T = t1 - t0
    tau = (t - t0) / T
    out = []
    coeffs = list(_SMOOTH)
    for k in range(5):
        out.append(amplitude * sum(c * tau**i for i, c in enumerate(coeffs)) / T**k)
        coeffs = [i * c for i, c in enumerate(coeffs)][1:]
    return out


@dataclass
class MartiniTrajectory(Trajectory):
    start_ned_m: tuple[float, float, float] = (0.0, 0.0, -2.0)
    dx_m: float = 2.0
    dy_m: float = 2.0
    climb_m: float = 4.0
    dyaw_rad: float = math.pi / 6
    duration_s: float = 45.0
    name: str = "martini2010"

    def _derivs(self, t: float):
        x = smoothstep_derivs(t, 5.0, 15.0, self.dx_m)
        y = smoothstep_derivs(t, 10.0, 20.0, self.dy_m)
        z = [-v for v in smoothstep_derivs(t, 20.0, 40.0, self.climb_m)]
        yaw = smoothstep_derivs(t, 5.0, 15.0, self.dyaw_rad)
        x[0] += self.start_ned_m[0]
        y[0] += self.start_ned_m[1]
        z[0] += self.start_ned_m[2]
        return x, y, z, yaw
