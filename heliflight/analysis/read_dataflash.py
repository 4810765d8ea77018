"""Reader for ArduPilot DataFlash logs (.bin), an own vectorised parser of the published format.

Every message is ``0xA3 0x95 id payload``; FMT messages (id 128: Type B, Length B, Name n,
Format N, Columns Z) define the others' layout (little-endian, packed). One pass locates the
messages (resynchronising on corrupt bytes), then each type is decoded at once with a numpy
structured dtype. Times are ``TimeUS`` (or ``TimeMS``) from the first message.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymavlink import mavutil

from heliflight.analysis.series import LogData, Progress, load_mapped, Series, Signal, Signals, signal_from

HEAD = b"\xa3\x95"
FMT_ID = 128
FMT_LEN = 89
# format char -> (numpy dtype, scale); from ArduPilot AP_Logger/LogStructure.h
TYPES: dict[str, tuple[str, float | None]] = {
    "a": ("(32,)<i2", None), "b": ("i1", None), "B": ("u1", None), "h": ("<i2", None), "H": ("<u2", None),
    "i": ("<i4", None), "I": ("<u4", None), "f": ("<f4", None), "d": ("<f8", None), "g": ("<f2", None),
    "n": ("S4", None), "N": ("S16", None), "Z": ("S64", None), "c": ("<i2", 0.01), "C": ("<u2", 0.01),
    "e": ("<i4", 0.01), "E": ("<u4", 0.01), "L": ("<i4", 1e-7), "M": ("u1", None), "q": ("<i8", None),
    "Q": ("<u8", None),
}


@dataclass
class Fmt:
    type_id: int
    length: int
    name: str
    fmt: str
    columns: list[str]
    dtype: np.dtype | None


def _make_fmt(type_id: int, length: int, name: str, fmt: str, cols: str) -> Fmt:
    columns = [c for c in cols.split(",") if c] if cols else []
    try:
        if len(columns) != len(fmt):
            raise ValueError
        dt = np.dtype([(c, TYPES[ch][0]) for c, ch in zip(columns, fmt)])
        if dt.itemsize != length - 3:
            raise ValueError
    except (KeyError, ValueError, TypeError):
        dt = None  # undecodable layout: messages still counted and skipped
    return Fmt(type_id, length, name, fmt, columns, dt)


def _parse_fmt(buf, pos: int) -> Fmt:
    p = pos + 3
    type_id, length = buf[p], buf[p + 1]
    name = bytes(buf[p + 2:p + 6]).rstrip(b"\0").decode("ascii", "replace")
    fmt = bytes(buf[p + 6:p + 22]).rstrip(b"\0").decode("ascii", "replace")
    cols = bytes(buf[p + 22:p + 86]).rstrip(b"\0").decode("ascii", "replace")
    return _make_fmt(type_id, length, name, fmt, cols)


def load_dataflash(path: str, progress: bool = False) -> LogData:
    return load_mapped(path, "dataflash", _read, progress)


def _read(buf, size: int, log: LogData, prog: Progress) -> None:
    fmts: dict[int, Fmt] = {FMT_ID: _make_fmt(FMT_ID, FMT_LEN, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")}
    offsets: dict[int, list[int]] = {}
    lengths = {FMT_ID: FMT_LEN}
    pos = 0
    skipped = 0
    regions: list[str] = []
    next_report = 1 << 20
    while pos + 3 <= size:
        if buf[pos] != 0xA3 or buf[pos + 1] != 0x95 or buf[pos + 2] not in lengths:
            nxt = buf.find(HEAD, pos + 1)
            while nxt >= 0 and (nxt + 3 > size or buf[nxt + 2] not in lengths):
                nxt = buf.find(HEAD, nxt + 1)
            nxt = size if nxt < 0 else nxt
            regions.append(f"{nxt - pos} bytes at byte {pos}")
            skipped += nxt - pos
            pos = nxt
            continue
        mid = buf[pos + 2]
        ln = lengths[mid]
        if pos + ln > size:
            log.problem = f"truncated message at byte {pos} (needs {ln} bytes, {size - pos} left)"
            break
        if mid == FMT_ID:
            fm = _parse_fmt(buf, pos)
            fmts[fm.type_id] = fm
            lengths[fm.type_id] = fm.length
        offsets.setdefault(mid, []).append(pos)
        pos += ln
        if pos >= next_report:
            prog(pos)
            next_report = pos + (1 << 20)
    prog.close()
    if pos + 3 > size and pos < size and log.problem is None:
        log.problem = f"truncated message at byte {pos} ({size - pos} bytes left)"
    log.bytes_read = pos
    raw = np.frombuffer(buf, dtype=np.uint8)
    decoded: dict[str, np.ndarray] = {}
    counts: dict[str, int] = {}
    for mid, offs in offsets.items():
        fm = fmts[mid]
        counts[fm.name] = counts.get(fm.name, 0) + len(offs)
        if fm.dtype is None:
            continue
        idx = np.asarray(offs, dtype=np.int64)[:, None] + 3 + np.arange(fm.length - 3)
        rec = raw[idx].copy().view(fm.dtype).ravel()
        decoded[fm.name] = rec if fm.name not in decoded else np.concatenate([decoded[fm.name], rec])
    del raw
    log.counts = counts
    log.n_messages = sum(counts.values())
    log.n_corrupt = len(regions)
    if regions:
        note = f"{len(regions)} corrupt region(s) skipped ({skipped} bytes; first: {regions[0]})"
        log.problem = note if log.problem is None else f"{log.problem}; {note}"
    _to_series(log, decoded, fmts)
    if log.problem is not None and log.problem.startswith("truncated"):
        log.problem += f", after t={log.t_end_s:.3f} s"
    log.complete = log.problem is None
    log.signals = dataflash_signals(log)


def _to_series(log: LogData, decoded: dict[str, np.ndarray], fmts: dict[int, Fmt]) -> None:
    scales = {f.name: {c: TYPES[ch][1] for c, ch in zip(f.columns, f.fmt) if TYPES.get(ch, (0, None))[1]}
              for f in fmts.values() if f.dtype is not None}
    times = {}
    for name, rec in decoded.items():
        if "TimeUS" in rec.dtype.names:
            times[name] = rec["TimeUS"].astype(float) * 1e-6
        elif "TimeMS" in rec.dtype.names:
            times[name] = rec["TimeMS"].astype(float) * 1e-3
    lo, hi = _plausible_span(times)
    dropped = 0
    for name in list(times):
        t = times[name]
        keep = (t == 0) | ((t >= lo) & (t <= hi))  # zero: written before the clock ran
        if not keep.all():
            dropped += int((~keep).sum())
            times[name], decoded[name] = t[keep], decoded[name][keep]
    if dropped:
        note = f"{dropped} message(s) with implausible time stamps dropped (outside {lo:.3f}..{hi:.3f} s boot time)"
        log.problem = note if log.problem is None else f"{log.problem}; {note}"
    t0 = lo
    log.t_start_s, log.t_end_s = 0.0, float(hi - lo)
    log.meta["boot_time_start_s"] = t0
    for name, t in times.items():
        rec = decoded[name]
        cols = {}
        for c in rec.dtype.names:
            if rec.dtype[c].kind in "iuf" and rec.dtype[c].shape == ():
                v = rec[c].astype(float)
                sc = scales[name].get(c)
                cols[c] = v * sc if sc else v
        log.series[name] = Series(name, t - t0, cols)
    _events(log, decoded, times, t0)


MAX_TIME_GAP_S = 60.0  # no message type at all for a minute: not one boot's log (overwritten blocks)


def _plausible_span(times: dict[str, np.ndarray]) -> tuple[float, float]:
    """Boot-time span (s) of the log: the largest run of stamps without a gap over MAX_TIME_GAP_S.
    Zero stamps (messages written before the clock) and blocks of an older, overwritten log
    (or garbage like 1.8e13 s) fall outside it."""
    allt = np.concatenate([t[t > 0] for t in times.values()]) if times else np.zeros(0)
    if not len(allt):
        return 0.0, 0.0
    allt.sort()
    cuts = np.flatnonzero(np.diff(allt) > MAX_TIME_GAP_S) + 1
    bounds = np.concatenate([[0], cuts, [len(allt)]])
    k = int(np.argmax(np.diff(bounds)))
    return float(allt[bounds[k]]), float(allt[bounds[k + 1] - 1])


ERR_SUBSYS = {2: "radio", 3: "compass", 5: "radio failsafe", 6: "battery failsafe", 8: "GCS failsafe",
              9: "fence", 10: "flight mode", 11: "GPS", 12: "crash check", 13: "flip", 15: "parachute",
              16: "EKF check", 17: "EKF failsafe", 18: "barometer", 19: "CPU load failsafe",
              20: "ADSB failsafe", 21: "terrain", 22: "navigation", 23: "terrain failsafe",
              24: "EKF primary", 25: "thrust loss", 26: "sensor failsafe", 27: "leak failsafe",
              28: "pilot input", 29: "vibration failsafe", 30: "internal error", 31: "deadreckon failsafe"}
EV_NAMES = {10: "ARMED", 11: "DISARMED", 15: "AUTO_ARMED", 17: "LAND_COMPLETE_MAYBE", 18: "LAND_COMPLETE",
            19: "LOST_GPS", 21: "FLIP_START", 22: "FLIP_END", 25: "SET_HOME", 28: "NOT_LANDED",
            54: "MOTORS_EMERGENCY_STOPPED", 55: "MOTORS_EMERGENCY_STOP_CLEARED",
            56: "MOTORS_INTERLOCK_DISABLED", 57: "MOTORS_INTERLOCK_ENABLED", 58: "ROTOR_RUNUP_COMPLETE",
            59: "ROTOR_SPEED_BELOW_CRITICAL", 60: "EKF_ALT_RESET", 61: "LAND_CANCELLED_BY_PILOT",
            62: "EKF_YAW_RESET", 67: "GPS_PRIMARY_CHANGED", 73: "LAND_REPO_ACTIVE"}
"""ArduPilot LogEvent ids (AP_Logger.h)."""


def _str(v) -> str:
    return bytes(v).rstrip(b"\0").decode("ascii", "replace")


def _events(log: LogData, decoded, times, t0: float) -> None:
    ev = log.events
    vehicle = "copter"
    for m in decoded.get("MSG", ()):
        word = _str(m["Message"]).split(" ")[0]
        if word in ("ArduPlane", "ArduRover", "Rover", "ArduSub"):
            vehicle = {"ArduPlane": "plane", "ArduRover": "rover", "Rover": "rover", "ArduSub": "sub"}[word]
            break
    modemap = {"copter": mavutil.mode_mapping_acm, "plane": mavutil.mode_mapping_apm,
               "rover": mavutil.mode_mapping_rover, "sub": mavutil.mode_mapping_sub}[vehicle]
    for name, rec in decoded.items():
        if name not in ("MSG", "MODE", "ARM", "EV", "ERR") or name not in times:
            continue
        for t, m in zip(times[name] - t0, rec):
            t = float(t)
            if name == "MSG":
                text = _str(m["Message"])
                kind = "failsafe" if "failsafe" in text.lower() else "statustext"
                ev.append({"t_s": t, "kind": kind, "message": text, "data": {}})
            elif name == "MODE":
                num = int(m["ModeNum"]) if "ModeNum" in rec.dtype.names else int(m["Mode"])
                mode = modemap.get(num, f"MODE({num})")
                ev.append({"t_s": t, "kind": "mode", "message": mode,
                           "data": {"mode": mode, "mode_num": num,
                                    "reason": int(m["Rsn"]) if "Rsn" in rec.dtype.names else None}})
            elif name == "ARM":
                armed = bool(m["ArmState"])
                ev.append({"t_s": t, "kind": "arm" if armed else "disarm",
                           "message": "armed" if armed else "disarmed", "data": {}})
            elif name == "EV":
                eid = int(m["Id"])
                ev.append({"t_s": t, "kind": "info", "message": EV_NAMES.get(eid, f"EV {eid}"), "data": {"id": eid}})
            elif name == "ERR":
                sub, code = int(m["Subsys"]), int(m["ECode"])
                label = ERR_SUBSYS.get(sub, f"subsystem {sub}")
                kind = "failsafe" if ("failsafe" in label and code != 0) else "info"
                ev.append({"t_s": t, "kind": kind, "message": f"ERR {label} code {code}"
                           + (" (cleared)" if code == 0 else ""), "data": {"subsys": sub, "ecode": code}})
    ev.sort(key=lambda e: e["t_s"])


def _first_instance(s: Series | None, col: str) -> Series | None:
    """Only the first instance (IMU 0, EKF core 0) of a multi-instance message."""
    if s is None or col not in s.cols:
        return s
    return s.select(s.cols[col] == np.nanmin(s.cols[col]))


def dataflash_signals(log: LogData) -> Signals:
    S = log.series.get
    s = Signals()
    xkf1 = _first_instance(S("XKF1"), "C") or _first_instance(S("NKF1"), "C")
    s.pos_ned_m = signal_from(xkf1, ("PN", "PE", "PD"), "xyz", "m")
    s.vel_ned_m_s = signal_from(xkf1, ("VN", "VE", "VD"), "xyz", "m/s")
    pn, pe, pd = S("PSCN"), S("PSCE"), S("PSCD")
    if pn is not None and pe is not None and pd is not None and len(pn) and len(pe) and len(pd):
        t = pn.t_s
        vals = np.column_stack([pn["TPN"], np.interp(t, pe.t_s, pe["TPE"]), np.interp(t, pd.t_s, pd["TPD"])])
        inside = (t >= max(pe.t_s[0], pd.t_s[0])) & (t <= min(pe.t_s[-1], pd.t_s[-1]))
        s.ref_pos_ned_m = Signal(t[inside], vals[inside], tuple("xyz"), "m")
    deg = np.pi / 180.0
    s.euler_rad = signal_from(S("ATT"), ("Roll", "Pitch", "Yaw"), ("roll", "pitch", "yaw"), "rad", deg)
    imu = _first_instance(S("IMU"), "I")
    s.gyro_rad_s = signal_from(imu, ("GyrX", "GyrY", "GyrZ"), "xyz", "rad/s")
    s.accel_m_s2 = signal_from(imu, ("AccX", "AccY", "AccZ"), "xyz", "m/s^2")
    rate = S("RATE")
    s.rates_frd_rad_s = signal_from(rate, ("R", "P", "Y"), "pqr", "rad/s", deg) if rate is not None else s.gyro_rad_s
    rc = S("RCOU")
    if rc is not None:
        chans = [f"C{i}" for i in range(1, 15) if f"C{i}" in rc.cols and np.any(rc.cols[f"C{i}"] > 0)]
        s.inputs = signal_from(rc, chans, chans, "PWM us")
    return s
