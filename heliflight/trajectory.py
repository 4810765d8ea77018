"""Reference trajectories with analytic time derivatives up to 4th order (NED, yaw).

Each trajectory maps t_s -> ``Reference`` (position derivatives 0..4, yaw derivatives 0..4).
Paper trajectories are given in their own frames and converted here:
- seed 000 (Wang 2019, Sec. 4): climbing figure eight, height 6(1-e^-0.2t) -> NED z = -6(1-e^-0.2t);
- seed 001 (Zou & Huo 2016, Sec. 5): circle [5 cos 0.2t, 5 sin 0.2t, 5] in z-up -> NED (x, -y, -z);
- seed 002 (Martini et al. 2010, Sec. 5): smooth rest-to-rest moves and a climb through the gust.
``Shifted`` moves a trajectory so it starts from the vehicle's current position and yaw.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from heliflight.types import Reference

_ZERO5 = (0.0, 0.0, 0.0, 0.0, 0.0)


def _cos_derivs(a: float, w: float, t: float, phase: float = 0.0) -> list[float]:
    """Derivatives 0..4 of a cos(w t + phase)."""
    c, s = math.cos(w * t + phase), math.sin(w * t + phase)
    return [a * c, -a * w * s, -a * w * w * c, a * w**3 * s, a * w**4 * c]


def _sin_derivs(a: float, w: float, t: float, phase: float = 0.0) -> list[float]:
    """Derivatives 0..4 of a sin(w t + phase)."""
    c, s = math.cos(w * t + phase), math.sin(w * t + phase)
    return [a * s, a * w * c, -a * w * w * s, -a * w**3 * c, a * w**4 * s]


class Trajectory:
    """Base: subclasses implement ``_derivs(t) -> (x[5], y[5], z[5], yaw[5])``."""

    name = "trajectory"
    duration_s: float = math.inf

    def _derivs(self, t: float):  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, t_s: float) -> Reference:
        x, y, z, yaw = self._derivs(t_s)
        return Reference(t_s=t_s, pos_ned_m=np.array([x, y, z]).T.copy(), yaw_rad=np.array(yaw, dtype=float))

    def max_speed_m_s(self, dt_s: float = 0.05) -> float:
        """Largest reference speed over the trajectory (sampled; for envelope checks)."""
        horizon = self.duration_s if math.isfinite(self.duration_s) else 120.0
        ts = np.arange(0.0, horizon + dt_s, dt_s)
        return max(float(np.linalg.norm(self(t).pos_ned_m[1])) for t in ts)


@dataclass
class Hover(Trajectory):
    pos_ned_m: tuple[float, float, float] = (0.0, 0.0, -5.0)
    yaw_rad: float = 0.0
    duration_s: float = 60.0
    name: str = "hover"

    def _derivs(self, t: float):
        x, y, z = self.pos_ned_m
        return [x, 0, 0, 0, 0], [y, 0, 0, 0, 0], [z, 0, 0, 0, 0], [self.yaw_rad, 0, 0, 0, 0]


@dataclass
class ClimbingFigureEight(Trajectory):
    """Seed 000, Sec. 4: z_up = 6(1 - e^-0.2t); x = 10(1 - cos(pi(t-7)/36)), y = 6 sin(pi(t-7)/18) for t >= 7 s.

    As in the paper, x and y start at t = 7 s with a jump in d2x/dt2 and dy/dt (the 'waves around
    7 s' of its Fig. 5). Yaw reference 0.
    """

    climb_m: float = 6.0
    climb_rate_1_s: float = 0.2
    t_start_s: float = 7.0
    x_amp_m: float = 10.0
    y_amp_m: float = 6.0
    duration_s: float = 80.0
    name: str = "figure8"

    def _derivs(self, t: float):
        a, k = self.climb_m, self.climb_rate_1_s
        e = math.exp(-k * t)
        # NED z = -a (1 - e^-kt)
        z = [-a * (1.0 - e), -a * k * e, a * k * k * e, -a * k**3 * e, a * k**4 * e]
        if t < self.t_start_s:
            x = list(_ZERO5)
            y = list(_ZERO5)
        else:
            tau = t - self.t_start_s
            x = _cos_derivs(-self.x_amp_m, math.pi / 36.0, tau)
            x[0] += self.x_amp_m
            y = _sin_derivs(self.y_amp_m, math.pi / 18.0, tau)
        return x, y, z, list(_ZERO5)


@dataclass
class Circle(Trajectory):
    """Seed 001, Sec. 5: [R cos wt, R sin wt, h] in its z-up frame, i.e. NED [R cos wt, -R sin wt, -h]."""

    radius_m: float = 5.0
    omega_rad_s: float = 0.2
    height_m: float = 5.0
    yaw_rad: float = 0.0
    duration_s: float = 60.0
    name: str = "circle"

    def _derivs(self, t: float):
        x = _cos_derivs(self.radius_m, self.omega_rad_s, t)
        y = _sin_derivs(-self.radius_m, self.omega_rad_s, t)
        return x, y, [-self.height_m, 0, 0, 0, 0], [self.yaw_rad, 0, 0, 0, 0]


@dataclass
class AccelerateThenCircle(Trajectory):
    """Seed 001, Sec. 5.2: z-up [a t^2, 0, h] for t <= t_switch, then
    [R cos w(t - t_switch), R sin w(t - t_switch), h]; NED (x, -y, -z). The velocity jumps at
    t_switch (from [2 a t_switch, 0, 0] to [0, R w, 0]), as in the paper's comparison case."""

    accel_coeff_m_s2: float = 0.1
    t_switch_s: float = 10.0
    radius_m: float = 10.0
    omega_rad_s: float = 0.2
    height_m: float = 5.0
    duration_s: float = 60.0
    name: str = "accelerate-circle"

    def _derivs(self, t: float):
        z = [-self.height_m, 0.0, 0.0, 0.0, 0.0]
        if t <= self.t_switch_s:
            c = self.accel_coeff_m_s2
            return [c * t * t, 2 * c * t, 2 * c, 0.0, 0.0], list(_ZERO5), z, list(_ZERO5)
        tau = t - self.t_switch_s
        x = _cos_derivs(self.radius_m, self.omega_rad_s, tau)
        y = _sin_derivs(-self.radius_m, self.omega_rad_s, tau)
        return x, y, z, list(_ZERO5)


@dataclass
class Shifted(Trajectory):
    """``base`` translated by ``offset_ned_m`` and its yaw offset by ``yaw_offset_rad``.

    Used to start a mission from the vehicle's current position: offset = p_now - base(0).
    """

    base: Trajectory = field(default_factory=Hover)
    offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_offset_rad: float = 0.0

    def __post_init__(self):
        self.name = self.base.name
        self.duration_s = self.base.duration_s

    def _derivs(self, t: float):
        x, y, z, yaw = (list(v) for v in self.base._derivs(t))
        x[0] += self.offset_ned_m[0]
        y[0] += self.offset_ned_m[1]
        z[0] += self.offset_ned_m[2]
        yaw[0] += self.yaw_offset_rad
        return x, y, z, yaw


def starting_at(base: Trajectory, pos_ned_m, yaw_rad: float | None = None) -> Shifted:
    """``base`` moved so that it starts at ``pos_ned_m`` (and at ``yaw_rad`` if given)."""
    r0 = base(0.0)
    off = np.asarray(pos_ned_m, dtype=float) - r0.pos_ned_m[0]
    dyaw = 0.0 if yaw_rad is None else yaw_rad - float(r0.yaw_rad[0])
    return Shifted(base=base, offset_ned_m=tuple(off.tolist()), yaw_offset_rad=dyaw)


TRAJECTORIES = {"hover": Hover, "figure8": ClimbingFigureEight, "circle": Circle}


# -- seed 002's gust case (Martini, Leonard, Abba 2010, Sec. 5, Fig. 2) --------------------------
# Fig. 2 ("desired trajectories") did not survive extraction; what the text fixes is that the
# helicopter rises at V = 0.5 m/s while the gust acts (28-33 s; 2.1 = 2 pi V / Lu). Our reading:
# smooth rest-to-rest moves (9th-order smoothstep, derivatives 1..4 zero at both ends, so the
# reference is C4 as AFLC's 4th-order chain needs): x +2 m over 5-15 s, y +2 m over 10-20 s,
# yaw +pi/6 over 5-15 s, and a climb of 4 m over 20-40 s whose peak rate 0.49 m/s falls at 30 s.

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
