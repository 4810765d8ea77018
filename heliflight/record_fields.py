"""The per-cycle fields of a flight record (docs/record_format.md): one list for every writer.

``CYCLE_FIELDS`` names the columns; ``cycle_row`` builds one row from the layers' types. Optional
parts (SITL truth, loop timing) are NaN when absent.
"""
from __future__ import annotations

import math
from typing import Sequence

from heliflight.types import DISTURBANCE_NAMES, INPUT_NAMES, ControlCommand, Reference, StateEstimate

_XYZ = ("x", "y", "z")
CYCLE_FIELDS: tuple[str, ...] = (
    "t_s",
    *(f"est.pos_ned_m.{a}" for a in _XYZ),
    *(f"est.vel_ned_m_s.{a}" for a in _XYZ),
    *(f"est.euler_rad.{a}" for a in ("roll", "pitch", "yaw")),
    *(f"est.rates_frd_rad_s.{a}" for a in ("p", "q", "r")),
    *(f"ref.pos_ned_m.{a}" for a in _XYZ),
    "ref.yaw_rad",
    *(f"cmd.u_rad.{n}" for n in INPUT_NAMES),
    *(f"cmd.sat.{n}" for n in INPUT_NAMES),
    *(f"cmd.rates_sp_frd_rad_s.{a}" for a in ("p", "q", "r")),
    "cmd.thrust_per_mass_m_s2",
    *(f"obs.d_hat.{d}" for d in DISTURBANCE_NAMES),
    *(f"truth.d.{d}" for d in DISTURBANCE_NAMES),
    *(f"truth.pos_ned_m.{a}" for a in _XYZ),
    "loop.period_s",
    "loop.overrun",
    "loop.latency_s",
    "tel.age_s",
)
_NAN6 = (math.nan,) * 6
_NAN3 = (math.nan,) * 3


def record_row(t_s: float, est: StateEstimate, ref_pos_ned_m, ref_yaw_rad: float, u_rad, saturated,
               rates_sp_frd_rad_s, thrust_per_mass_m_s2: float, d_hat=None, truth_d=None, truth_pos_ned_m=None,
               loop: Sequence[float] = (math.nan, math.nan, math.nan, math.nan)) -> list[float]:
    """One row in ``CYCLE_FIELDS`` order; ``loop`` = (period_s, overrun, latency_s, age_s); None: NaN."""
    return [
        float(t_s),
        *est.pos_ned_m.tolist(),
        *est.vel_ned_m_s.tolist(),
        *est.euler_rad.tolist(),
        *est.rates_frd_rad_s.tolist(),
        *(float(v) for v in ref_pos_ned_m),
        float(ref_yaw_rad),
        *(float(v) for v in u_rad),
        *(1.0 if s else 0.0 for s in saturated),
        *(float(v) for v in rates_sp_frd_rad_s),
        float(thrust_per_mass_m_s2),
        *(_NAN6 if d_hat is None else (float(v) for v in d_hat)),
        *(_NAN6 if truth_d is None else (float(v) for v in truth_d)),
        *(_NAN3 if truth_pos_ned_m is None else (float(v) for v in truth_pos_ned_m)),
        *(float(v) for v in loop),
    ]


def cycle_row(
    t_s: float,
    est: StateEstimate,
    ref: Reference,
    cmd: ControlCommand,
    d_hat: Sequence[float] = _NAN6,
    truth_d: Sequence[float] = _NAN6,
    truth_pos_ned_m: Sequence[float] = _NAN3,
    loop: Sequence[float] = (math.nan, math.nan, math.nan, math.nan),
) -> list[float]:
    """One row of a law's command (``heliflight.sim``) in ``CYCLE_FIELDS`` order."""
    return record_row(t_s, est, ref.pos_ned_m[0], float(ref.yaw_rad[0]), cmd.u_rad, cmd.saturated,
                      cmd.rates_sp_frd_rad_s, cmd.thrust_per_mass_m_s2, d_hat, truth_d, truth_pos_ned_m, loop)
