"""Tracking metrics shared by ``heliflight sim``, ``heliflight demo`` and the log analysis."""
from __future__ import annotations

import math

import numpy as np

from heliflight.types import DISTURBANCE_NAMES, INPUT_NAMES

AXES = ("x", "y", "z")


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan


def wrap_pi_array(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def tracking_metrics(
    t_s: np.ndarray,
    pos_ned_m: np.ndarray,
    ref_pos_ned_m: np.ndarray,
    yaw_rad: np.ndarray,
    ref_yaw_rad: np.ndarray,
    t_settle_s: float = 30.0,
) -> dict:
    """RMS/max position error per axis over the whole run and after ``t_settle_s``; yaw RMS."""
    e = ref_pos_ned_m - pos_ned_m
    ey = wrap_pi_array(ref_yaw_rad - yaw_rad)
    late = t_s >= t_settle_s
    return {
        "rms_error_m": {a: _rms(e[:, i]) for i, a in enumerate(AXES)},
        "max_error_m": {a: float(np.max(np.abs(e[:, i]))) if e.size else math.nan for i, a in enumerate(AXES)},
        "rms_error_after_30s_m": {a: _rms(e[late, i]) for i, a in enumerate(AXES)},
        "rms_error_yaw_rad": _rms(ey),
        "rms_error_yaw_after_30s_rad": _rms(ey[late]),
    }


def sim_metrics(res) -> dict:
    """The JSON metrics of ``heliflight sim`` (keys fixed by the issue) for a ``SimResult``."""
    m = {
        "controller": res.controller,
        "scenario": res.scenario,
        "duration_s": res.duration_s,
        "diverged": bool(res.diverged),
    }
    m.update(tracking_metrics(res.t_s, res.x[:, 0:3], res.ref_pos_ned_m, res.x[:, 8], res.ref_yaw_rad))
    m["max_abs_roll_rad"] = float(np.max(np.abs(res.x[:, 6])))
    m["max_abs_pitch_rad"] = float(np.max(np.abs(res.x[:, 7])))
    m["max_abs_input_rad"] = {n: float(np.max(np.abs(res.u_rad[:, i]))) for i, n in enumerate(INPUT_NAMES)}
    m["saturation_time_fraction"] = {n: float(np.mean(res.u_sat[:, i])) for i, n in enumerate(INPUT_NAMES)}
    m["rms_disturbance_estimation_error"] = {
        n: _rms(res.d_hat[:, i] - res.d_true[:, i]) for i, n in enumerate(DISTURBANCE_NAMES)
    }
    m["wall_time_s"] = res.wall_time_s
    return m


def format_table(rows: list[dict]) -> str:
    """Terminal table of the main metrics, one column per run."""
    lines = []
    head = ["metric"] + [f"{r['controller']}" for r in rows]
    items = []
    for a in AXES:
        items.append((f"rms err {a} [m] 0-end", [r["rms_error_m"][a] for r in rows]))
    for a in AXES:
        items.append((f"rms err {a} [m] 30s-end", [r["rms_error_after_30s_m"][a] for r in rows]))
    for a in AXES:
        items.append((f"max err {a} [m]", [r["max_error_m"][a] for r in rows]))
    items.append(("rms err yaw [rad] 0-end", [r["rms_error_yaw_rad"] for r in rows]))
    items.append(("rms err yaw [rad] 30s-end", [r["rms_error_yaw_after_30s_rad"] for r in rows]))
    items.append(("max |roll| [rad]", [r["max_abs_roll_rad"] for r in rows]))
    items.append(("max |pitch| [rad]", [r["max_abs_pitch_rad"] for r in rows]))
    for n in INPUT_NAMES:
        items.append((f"max |d{n}| [rad]", [r["max_abs_input_rad"][n] for r in rows]))
    for n in DISTURBANCE_NAMES:
        items.append((f"rms est err {n}", [r["rms_disturbance_estimation_error"][n] for r in rows]))
    items.append(("diverged", [str(r["diverged"]) for r in rows]))
    w0 = max(len(i[0]) for i in items + [(head[0], [])])
    lines.append(head[0].ljust(w0) + "".join(h.rjust(14) for h in head[1:]))
    for name, vals in items:
        cells = "".join((f"{v:14.3e}" if isinstance(v, float) else str(v).rjust(14)) for v in vals)
        lines.append(name.ljust(w0) + cells)
    return "\n".join(lines)
