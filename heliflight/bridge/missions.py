"""Missions for the bridge: hover, the climbing figure eight (seed 000), the circle (seed 001) and
waypoint lists (YAML/CSV). Every mission starts at the vehicle's current position and gives
position and yaw with analytic derivatives up to 4th order; ``check_envelope`` runs before take-over.

Waypoint trajectory: rest-to-rest segments s(tau) = 126 tau^5 - 420 tau^6 + 540 tau^7 - 315 tau^8
+ 70 tau^9 (the degree-9 polynomial with s' ... s'''' = 0 at both ends), so position is C^4
across waypoints; segment time T = 2.4609 L / v (peak of s' is 315/128 = 2.4609) for cruise
speed v. Yaw follows the same profile (shortest turn) on each segment.

Waypoint files (coordinates relative to the start position, up positive)::

    # YAML                                  # CSV (header required; yaw_deg, hold_s optional)
    speed_m_s: 2.0                          north_m,east_m,up_m,yaw_deg,hold_s
    waypoints:                              0,0,5,0,2
      - {north_m: 0, east_m: 0, up_m: 5, yaw_deg: 0, hold_s: 2}
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from heliflight.frames import wrap_pi
from heliflight.yamlfile import YamlFileError, load_yaml
from heliflight.bridge.safety import Envelope
from heliflight.trajectory import Circle, ClimbingFigureEight, Hover, Shifted, Trajectory, starting_at

BUILTIN = ("hover", "figure8", "circle")
_S_PEAK = 315.0 / 128.0
_S_COEF = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)


class MissionError(ValueError):
    """A mission could not be built or does not fit the envelope; the message says why."""


def _smooth(tau: float) -> list[float]:
    """s(tau) and d^k s / d tau^k, k = 1..4, of the rest-to-rest degree-9 polynomial."""
    tau = min(max(tau, 0.0), 1.0)
    out = []
    coef = list(_S_COEF)
    for _ in range(5):
        out.append(sum(c * tau**i for i, c in enumerate(coef)))
        coef = [i * c for i, c in enumerate(coef)][1:]
    return out


@dataclass
class Waypoints(Trajectory):
    """Piecewise rest-to-rest trajectory through ``points_ned_m`` (absolute) with yaw per point."""

    points_ned_m: tuple = ()
    yaws_rad: tuple = ()
    holds_s: tuple = ()
    speed_m_s: float = 2.0
    name: str = "waypoints"

    def __post_init__(self):
        pts = np.asarray(self.points_ned_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise MissionError("a waypoint trajectory needs a start and at least one waypoint")
        if not self.speed_m_s > 0:
            raise MissionError(f"speed_m_s must be positive, got {self.speed_m_s}")
        self._segs = []  # (t0, T, p0, p1, yaw0, dyaw, hold)
        t = 0.0
        for i in range(len(pts) - 1):
            length = float(np.linalg.norm(pts[i + 1] - pts[i]))
            dyaw = wrap_pi(self.yaws_rad[i + 1] - self.yaws_rad[i])
            # peak speed = speed_m_s, peak yaw rate <= 0.5 rad/s, at least 1 s per segment
            T = max(_S_PEAK * length / self.speed_m_s, abs(dyaw) * _S_PEAK / 0.5, 1.0)
            self._segs.append((t, T, pts[i], pts[i + 1], self.yaws_rad[i], dyaw))
            t += T + self.holds_s[i + 1]
        self.duration_s = t

    def _derivs(self, t: float):
        seg = self._segs[-1]
        for s in self._segs:
            if t < s[0] + s[1]:
                seg = s
                break
        t0, T, p0, p1, y0, dy = seg
        s = _smooth((t - t0) / T)
        scale = [1.0] + [T**-k for k in range(1, 5)]
        d = p1 - p0
        x = [p0[0] * (k == 0) + d[0] * s[k] * scale[k] for k in range(5)]
        y = [p0[1] * (k == 0) + d[1] * s[k] * scale[k] for k in range(5)]
        z = [p0[2] * (k == 0) + d[2] * s[k] * scale[k] for k in range(5)]
        yaw = [y0 * (k == 0) + dy * s[k] * scale[k] for k in range(5)]
        return x, y, z, yaw


def load_waypoints(path: str | Path, start_ned_m, start_yaw_rad: float) -> Waypoints:
    """Waypoints from a YAML or CSV file, relative to the start position (see module docstring)."""
    p = Path(path)
    speed = 2.0
    if p.suffix.lower() == ".csv":
        try:
            text = p.read_bytes().decode("utf-8")
        except OSError as exc:
            raise MissionError(f"{p}: cannot read waypoint file: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise MissionError(f"{p}: waypoint file is not UTF-8 text (offset {exc.start})") from None
        try:
            rows = list(csv.DictReader(text.splitlines()))
        except csv.Error as exc:
            raise MissionError(f"{p}: not valid CSV: {exc}") from None
    elif p.suffix.lower() in (".yaml", ".yml"):
        try:
            doc = load_yaml(p, "waypoint file")
        except YamlFileError as exc:
            raise MissionError(str(exc)) from None
        if not isinstance(doc, dict) or not isinstance(doc.get("waypoints"), list):
            raise MissionError(f"{p}: expected a mapping with a 'waypoints' list")
        rows = doc["waypoints"]
        speed = doc.get("speed_m_s", speed)
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not 0 < speed <= 50:
            raise MissionError(f"{p}: key 'speed_m_s': expected a number in (0, 50], got {speed!r}")
    else:
        raise MissionError(f"{p}: waypoint files must end in .yaml, .yml or .csv")
    if not rows:
        raise MissionError(f"{p}: no waypoints")
    start = np.asarray(start_ned_m, dtype=float)
    pts, yaws, holds = [start], [float(start_yaw_rad)], [0.0]
    for i, row in enumerate(rows):
        where = f"{p}: waypoint {i + 1}"
        if not isinstance(row, dict):
            raise MissionError(f"{where}: expected a mapping with north_m, east_m, up_m")
        unknown = set(row) - {"north_m", "east_m", "up_m", "yaw_deg", "hold_s"}
        if unknown:
            raise MissionError(f"{where}: unknown key '{sorted(unknown)[0]}'; allowed: north_m, east_m, up_m, yaw_deg, hold_s")
        vals = {}
        for key, default in (("north_m", None), ("east_m", None), ("up_m", None), ("yaw_deg", math.degrees(yaws[-1])), ("hold_s", 0.0)):
            raw = row.get(key, default)
            if raw in (None, ""):
                if default is None:
                    raise MissionError(f"{where}: missing '{key}'")
                raw = default
            try:
                v = float(raw)
            except (TypeError, ValueError):
                raise MissionError(f"{where}: '{key}' must be a number, got {raw!r}") from None
            if not math.isfinite(v) or (key == "hold_s" and v < 0):
                raise MissionError(f"{where}: '{key}' must be a finite{' non-negative' if key == 'hold_s' else ''} number, got {raw!r}")
            vals[key] = v
        pts.append(start + np.array([vals["north_m"], vals["east_m"], -vals["up_m"]]))
        yaws.append(math.radians(vals["yaw_deg"]))
        holds.append(vals["hold_s"])
    return Waypoints(points_ned_m=tuple(map(tuple, pts)), yaws_rad=tuple(yaws), holds_s=tuple(holds),
                     speed_m_s=float(speed), name=p.stem)


@dataclass(frozen=True)
class Mission:
    name: str
    trajectory: Trajectory
    duration_s: float
    excitation: object = None  # heliflight.bridge.excitation.Excitation of an identify mission
    scale: float = 1.0  # figure eight: its size relative to seed 000's (fitted to the envelope)
    note: str = ""  # what was changed to fit the envelope, for the log and the record

    def moved_to(self, pos_ned_m) -> "Mission":
        """The same mission translated to start at ``pos_ned_m`` (heading and shape kept)."""
        traj = self.trajectory
        off = np.asarray(pos_ned_m, dtype=float) - traj(0.0).pos_ned_m[0]
        if isinstance(traj, Shifted):
            moved = replace(traj, offset_ned_m=tuple((np.asarray(traj.offset_ned_m) + off).tolist()))
        else:
            moved = Shifted(base=traj, offset_ned_m=tuple(off.tolist()))
        return replace(self, trajectory=moved)


FENCE_USE = 0.8  # a fitted figure eight keeps to this fraction of the room between its start and the fence
MIN_SCALE = 0.1


def fitted_figure8(start_ned_m, envelope) -> tuple[ClimbingFigureEight, float, str]:
    """Seed 000's climbing figure eight (x 0..20 m north of the start, y +-6 m, 6 m of climb), scaled
    down as a whole (so its speeds and tilt too) until it keeps ``FENCE_USE`` of the room between the
    start and the envelope's geofence and altitude ceiling. (trajectory, scale, why) ; scale 1: as is."""
    base = ClimbingFigureEight()
    n0, e0, d0 = (float(v) for v in start_ned_m)
    room = {
        f"geofence north {envelope.north_m[1]:g} m": (float(envelope.north_m[1]) - n0) / (2 * base.x_amp_m),
        f"geofence east [{envelope.east_m[0]:g}, {envelope.east_m[1]:g}] m":
            min(float(envelope.east_m[1]) - e0, e0 - float(envelope.east_m[0])) / base.y_amp_m,
        f"altitude ceiling {envelope.altitude_m[1]:g} m": (float(envelope.altitude_m[1]) + d0) / base.climb_m,
    }
    why, r = min(room.items(), key=lambda kv: kv[1])
    s = min(1.0, FENCE_USE * r)
    if s >= 1.0:
        return base, 1.0, ""
    if s < MIN_SCALE:
        raise MissionError(f"no room for a figure eight from NED [{n0:.1f}, {e0:.1f}, {d0:.1f}] m: the {why} is "
                           f"{r * 100:.0f} % of its size away")
    traj = ClimbingFigureEight(climb_m=base.climb_m * s, x_amp_m=base.x_amp_m * s, y_amp_m=base.y_amp_m * s)
    return traj, s, (f"figure eight scaled x{s:.2f} ({2 * traj.x_amp_m:.1f} x {2 * traj.y_amp_m:.1f} m, climb "
                     f"{traj.climb_m:.1f} m) to keep {FENCE_USE:.0%} of the room to the {why}")


def make_mission(name: str, start_ned_m, start_yaw_rad: float, duration_s: float | None = None,
                 yaw: str = "auto", envelope=None) -> Mission:
    """Mission ``name`` (hover | figure8 | circle | identify[:axes] | a waypoint file) at ``start_ned_m``.

    identify[:roll,pitch,yaw,heave]: hover with the excitation of ``heliflight.bridge.excitation``.

    yaw: "current" holds the current heading as the yaw reference origin, "mission" keeps the
    mission's own yaw (the paper's figure eight: yaw 0 = north); "auto" = mission for figure8,
    current otherwise. With an ``envelope`` the figure eight is fitted to it (``fitted_figure8``).
    """
    start = np.asarray(start_ned_m, dtype=float)
    if name == "identify" or name.startswith("identify:"):
        from heliflight.bridge.excitation import make_excitation, parse_axes

        try:
            exc = make_excitation(parse_axes(name))
        except ValueError as err:
            raise MissionError(str(err)) from None
        traj = starting_at(Hover(), start, start_yaw_rad)
        dur = exc.duration_s if duration_s is None else float(duration_s)
        if not (math.isfinite(dur) and dur > 0):
            raise MissionError(f"mission duration must be positive and finite, got {dur}")
        return Mission(name, traj, dur, exc)
    scale, note = 1.0, ""
    if name in BUILTIN:
        keep_mission_yaw = yaw == "mission" or (yaw == "auto" and name == "figure8")
        base = {"hover": Hover(), "figure8": ClimbingFigureEight(), "circle": Circle()}[name]
        if name == "figure8" and envelope is not None:
            base, scale, note = fitted_figure8(start, envelope)
        traj = starting_at(base, start, None if keep_mission_yaw else start_yaw_rad)
    elif Path(name).suffix.lower() in (".yaml", ".yml", ".csv"):
        traj = load_waypoints(name, start, start_yaw_rad)
    else:
        raise MissionError(f"unknown mission '{name}': use one of {list(BUILTIN)} or a waypoint file (.yaml/.csv)")
    dur = traj.duration_s if duration_s is None else float(duration_s)
    if not (math.isfinite(dur) and dur > 0):
        raise MissionError(f"mission duration must be positive and finite, got {dur}")
    return Mission(traj.name, traj, dur, scale=scale, note=note)


@dataclass(frozen=True)
class Extent:
    """What a mission's reference reaches (sampled): north, east and up (above home) ranges in m,
    the largest speed and the tilt its thrust vector needs."""

    north_m: tuple[float, float]
    east_m: tuple[float, float]
    up_m: tuple[float, float]
    speed_m_s: float
    tilt_rad: float

    def moved(self, d_ned_m) -> "Extent":
        """The extent of the mission translated by ``d_ned_m`` (speed and tilt do not change)."""
        n, e, d = (float(v) for v in d_ned_m)
        return replace(self, north_m=(self.north_m[0] + n, self.north_m[1] + n),
                       east_m=(self.east_m[0] + e, self.east_m[1] + e), up_m=(self.up_m[0] - d, self.up_m[1] - d))


def extent(mission: Mission, g_m_s2: float = 9.81, dt_s: float = 0.05) -> Extent:
    """Sample the reference every ``dt_s`` (its cost grows with the duration: run it before flight).

    The tilt a trajectory needs is that of its thrust vector, acos(g - a_z) / |g e3 - a|.
    """
    pos, speed, tilt = [], 0.0, 0.0
    for t in np.arange(0.0, mission.duration_s + 1e-9, dt_s):
        ref = mission.trajectory(float(t))
        pos.append(ref.pos_ned_m[0])
        a = ref.pos_ned_m[2]
        f = np.array([-a[0], -a[1], g_m_s2 - a[2]])
        speed = max(speed, float(np.linalg.norm(ref.pos_ned_m[1])))
        tilt = max(tilt, math.acos(min(1.0, max(-1.0, f[2] / max(float(np.linalg.norm(f)), 1e-9)))))
    p = np.asarray(pos)
    lo, hi = p.min(axis=0), p.max(axis=0)
    return Extent((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), (float(-hi[2]), float(-lo[2])),
                  speed, tilt)


def envelope_problems(ext: Extent, env: Envelope) -> list[str]:
    """Problems of a mission's extent against the envelope (geofence, altitude, speed, tilt); [] if it fits."""
    problems = []
    for (lo, hi), label, (a, b) in ((ext.north_m, "geofence north range", env.north_m),
                                    (ext.east_m, "geofence east range", env.east_m),
                                    (ext.up_m, "altitude range (up, above home)", env.altitude_m)):
        out = [v for v in (lo, hi) if not float(a) <= v <= float(b)]
        if out:
            problems.append(f"leaves the {label} [{float(a):g}, {float(b):g}] m (reaches {max(out, key=abs):.1f} m)")
    if ext.speed_m_s > env.max_speed_m_s:
        problems.append(f"needs {ext.speed_m_s:.1f} m/s > max_speed_m_s {float(env.max_speed_m_s):g}")
    if ext.tilt_rad > env.max_tilt_rad:
        problems.append(f"needs tilt {ext.tilt_rad:.2f} rad > max_tilt_rad {float(env.max_tilt_rad):g}")
    return problems


def check_envelope(mission: Mission, env: Envelope, g_m_s2: float = 9.81, dt_s: float = 0.05) -> list[str]:
    """Problems of the reference against the envelope; [] if it fits (``extent`` + ``envelope_problems``)."""
    return envelope_problems(extent(mission, g_m_s2, dt_s), env)
