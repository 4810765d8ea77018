"""Metrics of one log as a JSON-ready dict (pure functions of ``LogData``)."""
from __future__ import annotations

import math

import numpy as np
from scipy import signal as sps

from heliflight.analysis.series import LogData, Signal

AXES = ("x", "y", "z")


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def stats(v: np.ndarray) -> dict:
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0}
    return {"n": int(v.size), "mean": _f(v.mean()), "p50": _f(np.percentile(v, 50)),
            "p99": _f(np.percentile(v, 99)), "max": _f(v.max()), "min": _f(v.min())}


def rms(v: np.ndarray) -> float | None:
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    return _f(np.sqrt(np.mean(v * v))) if v.size else None


def tracking_error(pos: Signal, ref: Signal) -> tuple[np.ndarray, np.ndarray]:
    """(t, ref - pos) on the reference's time base, pos linearly interpolated (same base: exact).

    Desired minus actual, the sign convention of the laws (seed 000, Sec. 3.2) and ``heliflight sim``.
    """
    if len(pos.t_s) == len(ref.t_s) and np.array_equal(pos.t_s, ref.t_s):
        return ref.t_s, ref.values - pos.values
    inside = (ref.t_s >= pos.t_s[0]) & (ref.t_s <= pos.t_s[-1])
    t = ref.t_s[inside]
    p = np.column_stack([np.interp(t, pos.t_s, pos.values[:, k]) for k in range(3)])
    return t, ref.values[inside] - p


def axis_errors(err: np.ndarray, labels=AXES) -> tuple[dict, dict]:
    return ({a: rms(err[:, k]) for k, a in enumerate(labels)},
            {a: _f(np.nanmax(np.abs(err[:, k]))) if len(err) else None for k, a in enumerate(labels)})


def spectrum(sig: Signal, max_points: int = 4096) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Welch PSD of each column after resampling to the median sample period: (f_hz, psd, fs_hz)."""
    t = sig.t_s
    if len(t) < 32:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    fs = 1.0 / dt
    tu = np.arange(t[0], t[-1], dt)
    x = np.column_stack([np.interp(tu, t, sig.values[:, k]) for k in range(sig.values.shape[1])])
    nper = int(min(len(tu), 256 if len(tu) < max_points else 1024))
    f, p = sps.welch(x, fs=fs, nperseg=nper, axis=0, detrend="linear")
    return f, p, fs


def segments_of(log: LogData) -> list[dict]:
    """Mission segments from the record's meta, else flight-mode intervals."""
    segs = log.meta.get("segments")
    if isinstance(segs, list) and segs:
        return [{"name": str(s.get("name", i)), "t0_s": float(s["t0_s"]), "t1_s": float(s["t1_s"])}
                for i, s in enumerate(segs) if "t0_s" in s and "t1_s" in s]
    modes = modes_of(log)
    out = []
    for i, m in enumerate(modes):
        t1 = modes[i + 1]["t_s"] if i + 1 < len(modes) else log.t_end_s
        if t1 > m["t_s"]:
            out.append({"name": m["mode"], "t0_s": m["t_s"], "t1_s": t1})
    return out


def modes_of(log: LogData) -> list[dict]:
    out = []
    for e in log.events:
        if e["kind"] == "mode":
            mode = str(e.get("data", {}).get("mode", e["message"])) if isinstance(e.get("data"), dict) else e["message"]
            if not out or out[-1]["mode"] != mode:
                out.append({"t_s": e["t_s"], "mode": mode})
    return out


def message_rates(log: LogData) -> dict[str, float]:
    dur = log.t_end_s - log.t_start_s
    rates = {}
    for name, n in sorted(log.counts.items()):
        s = log.series.get(name)
        if s is not None and len(s) >= 2:
            span = float(s.t_s[-1] - s.t_s[0])
            rates[name] = (len(s) - 1) / span if span > 0 else None
        else:
            rates[name] = n / dur if dur > 0 else None
    return rates


def compute_metrics(log: LogData) -> dict:
    s = log.signals
    m: dict = {
        "file": log.path,
        "format": log.format,
        "complete": log.complete,
        "problem": log.problem,
        "recovered": log.recovered_message(),
        "duration_s": _f(log.t_end_s - log.t_start_s),
        "t_start_s": _f(log.t_start_s),
        "t_end_s": _f(log.t_end_s),
        "n_messages": log.n_messages,
        "message_counts": dict(sorted(log.counts.items())),
        "message_rates_hz": message_rates(log),
        "modes": modes_of(log),
        "events": log.events,
        "arming": [{"t_s": e["t_s"], "armed": e["kind"] == "arm"} for e in log.events if e["kind"] in ("arm", "disarm")],
        "n_failsafes": sum(e["kind"] == "failsafe" for e in log.events),
        "n_statustexts": sum(e["kind"] in ("statustext", "failsafe") for e in log.events),
    }
    if log.packet_loss is not None:
        m["packet_loss"] = log.packet_loss
    for k in ("controller", "airframe", "mission", "source"):
        if k in log.meta:
            m[k] = log.meta[k]
    if s.pos_ned_m is not None and s.ref_pos_ned_m is not None:
        t, err = tracking_error(s.pos_ned_m, s.ref_pos_ned_m)
        if len(t):
            m["rms_error_m"], m["max_error_m"] = axis_errors(err)
            m["rms_error_3d_m"] = rms(np.linalg.norm(err, axis=1))
            segs = []
            for seg in segments_of(log):
                sel = (t >= seg["t0_s"]) & (t < seg["t1_s"])
                if sel.any():
                    r, mx = axis_errors(err[sel])
                    segs.append({**seg, "rms_error_m": r, "max_error_m": mx})
            m["segments"] = segs
    if s.pos_ned_m is not None and s.truth_pos_ned_m is not None:
        _, err = tracking_error(s.pos_ned_m, s.truth_pos_ned_m)
        m["estimation_rms_error_m"], m["estimation_max_error_m"] = axis_errors(err)
    if s.loop_period_s is not None:
        per = s.loop_period_s.values[:, 0]
        m["loop_period_s"] = stats(per)
        if s.loop_overrun is not None:
            ov = s.loop_overrun.values[:, 0]
            m["loop_overruns"] = int(np.nansum(ov > 0.5))
            m["loop_overrun_pct"] = _f(100.0 * np.nanmean(ov > 0.5))
    if s.tel_age_s is not None:
        m["telemetry_age_s"] = stats(s.tel_age_s.values[:, 0])
    if s.latency_s is not None:
        m["telemetry_to_setpoint_latency_s"] = stats(s.latency_s.values[:, 0])
    if s.d_hat is not None:
        d = {}
        truth = {lab: k for k, lab in enumerate(s.truth_d.labels)} if s.truth_d is not None else {}
        for k, lab in enumerate(s.d_hat.labels):
            v = s.d_hat.values[:, k]
            e = {"mean": _f(np.nanmean(v)), "std": _f(np.nanstd(v)), "min": _f(np.nanmin(v)), "max": _f(np.nanmax(v))}
            if lab in truth:
                tv = np.interp(s.d_hat.t_s, s.truth_d.t_s, s.truth_d.values[:, truth[lab]])
                e["rms_estimation_error"] = rms(v - tv)
            d[lab] = e
        m["disturbance_estimates"] = d
    if s.inputs is not None:
        m["actuators"] = _actuators(s)
    if s.euler_rad is not None:
        e = s.euler_rad.values
        m["attitude_extremes_rad"] = {
            "roll_max_abs": _f(np.nanmax(np.abs(e[:, 0]))), "pitch_max_abs": _f(np.nanmax(np.abs(e[:, 1]))),
            "roll_min": _f(np.nanmin(e[:, 0])), "roll_max": _f(np.nanmax(e[:, 0])),
            "pitch_min": _f(np.nanmin(e[:, 1])), "pitch_max": _f(np.nanmax(e[:, 1]))}
    if s.rates_frd_rad_s is not None:
        r = s.rates_frd_rad_s.values
        m["rates_max_abs_rad_s"] = {lab: _f(np.nanmax(np.abs(r[:, k]))) for k, lab in enumerate(s.rates_frd_rad_s.labels)}
    vib = {}
    for key, sig in (("gyro", s.gyro_rad_s), ("accel", s.accel_m_s2)):
        if sig is None:
            continue
        sp = spectrum(sig)
        if sp is None:
            continue
        f, p, fs = sp
        axes = {}
        for k, lab in enumerate(sig.labels):
            band = f > 0
            i = int(np.argmax(p[band, k])) if band.any() else 0
            axes[lab] = {"std": _f(np.nanstd(sig.values[:, k])), "peak_hz": _f(f[band][i]) if band.any() else None,
                         "peak_psd": _f(p[band, k][i]) if band.any() else None}
        vib[key] = {"unit": sig.unit, "sample_rate_hz": _f(fs), "axes": axes}
    if vib:
        m["vibration"] = vib
    return m


def _actuators(s) -> dict:
    u = s.inputs
    out = {"unit": u.unit}
    sat = s.saturation
    dur = float(u.t_s[-1] - u.t_s[0]) if len(u) > 1 else 0.0
    for k, lab in enumerate(u.labels):
        v = u.values[:, k]
        e = {"mean": _f(np.nanmean(v)), "std": _f(np.nanstd(v)), "min": _f(np.nanmin(v)), "max": _f(np.nanmax(v))}
        flags = None
        if sat is not None and lab in sat.labels:
            flags = sat.values[:, sat.labels.index(lab)] > 0.5
        elif s.input_min is not None and s.input_max is not None:
            lo, hi = s.input_min[k], s.input_max[k]
            tol = 1e-9 * max(1.0, abs(hi - lo))
            flags = (v <= lo + tol) | (v >= hi - tol)
        if flags is not None:
            e["saturated_pct"] = _f(100.0 * np.mean(flags))
            if len(u) > 1:  # time in saturation: sum of the sample intervals that start saturated
                dt = np.diff(u.t_s)
                e["time_saturated_s"] = _f(np.sum(dt[flags[:-1]]))
        if s.input_min is not None and s.input_max is not None:
            e["limits"] = [_f(s.input_min[k]), _f(s.input_max[k])]
        out[lab] = e
    out["duration_s"] = _f(dur)
    return out
