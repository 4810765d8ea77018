"""Reader for the bridge's own flight record (heliflight.recorder)."""
from __future__ import annotations

import numpy as np

from heliflight.analysis.series import LogData, Progress, Series, Signal, Signals
from heliflight.recorder import read_record

AXES = ("x", "y", "z")


def _sig(rec_cols: dict[str, np.ndarray], t: np.ndarray, names: list[str], labels, unit: str) -> Signal | None:
    """A signal of these columns; None if one is missing or all are NaN (a part the writer did not have:
    the truth of a flight on an autopilot, the law's outputs under the autopilot's position controller)."""
    if not names or any(n not in rec_cols for n in names):
        return None
    if len(t) and all(np.isnan(rec_cols[n]).all() for n in names):
        return None
    return Signal(t, np.column_stack([rec_cols[n] for n in names]), tuple(labels), unit)


def _group(cols: dict[str, np.ndarray], t: np.ndarray, prefix: str, unit: str) -> Signal | None:
    names = [n for n in cols if n.startswith(prefix + ".")]
    return _sig(cols, t, names, [n[len(prefix) + 1:] for n in names], unit)


def load_record(path: str, progress: bool = False) -> LogData:
    prog = Progress(f"reading {path}", 1, force=progress)
    rec = read_record(path, progress=prog)
    prog.close()
    cols = {name: rec.data[:, i] for i, name in enumerate(rec.fields)}
    t = cols.get("t_s", rec.data[:, 0] if rec.data.size else np.zeros(0))
    series = {"cycle": Series("cycle", t, cols)}
    s = Signals()
    vec = lambda p, lab=AXES: [f"{p}.{a}" for a in lab]  # noqa: E731
    s.pos_ned_m = _sig(cols, t, vec("est.pos_ned_m"), AXES, "m")
    s.ref_pos_ned_m = _sig(cols, t, vec("ref.pos_ned_m"), AXES, "m")
    s.truth_pos_ned_m = _sig(cols, t, vec("truth.pos_ned_m"), AXES, "m")
    s.vel_ned_m_s = _sig(cols, t, vec("est.vel_ned_m_s"), AXES, "m/s")
    s.euler_rad = _sig(cols, t, vec("est.euler_rad", ("roll", "pitch", "yaw")), ("roll", "pitch", "yaw"), "rad")
    s.rates_frd_rad_s = _sig(cols, t, vec("est.rates_frd_rad_s", "pqr"), "pqr", "rad/s")
    s.gyro_rad_s = s.rates_frd_rad_s
    s.inputs = _group(cols, t, "cmd.u_rad", "rad")
    if s.inputs is not None:
        n = len(s.inputs.labels)
        for key, attr in (("u_min_rad", "input_min"), ("u_max_rad", "input_max")):
            lim = rec.meta.get(key)
            if isinstance(lim, (list, tuple)) and len(lim) == n:
                setattr(s, attr, np.asarray(lim, float))
    s.saturation = _group(cols, t, "cmd.sat", "")
    s.d_hat = _group(cols, t, "obs.d_hat", "")
    s.truth_d = _group(cols, t, "truth.d", "")
    for attr, name in (("loop_period_s", "loop.period_s"), ("loop_overrun", "loop.overrun"),
                       ("latency_s", "loop.latency_s"), ("tel_age_s", "tel.age_s")):
        setattr(s, attr, _sig(cols, t, [name], [name], ""))
    n = len(rec.data)
    log = LogData(path=path, format="record", series=series, counts={"cycle": n}, meta=dict(rec.meta),
                  signals=s, complete=rec.complete, events=[_event(e) for e in rec.events],
                  bytes_read=rec.bytes_read, file_size=rec.file_size, n_messages=n + len(rec.events))
    log.meta["record_version"] = rec.version
    if n:
        log.t_start_s, log.t_end_s = float(t[0]), float(t[-1])
    if not rec.complete:
        log.problem = rec.problem
    return log


def _event(e: dict) -> dict:
    return {"t_s": float(e.get("t_s", np.nan)), "kind": str(e.get("kind", "info")),
            "message": str(e.get("message", "")), "data": e.get("data", {})}
