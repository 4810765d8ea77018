"""Reader for PX4 ULog (.ulg) via pyulog (optional extra ``heliflight[ulog]``).

pyulog decodes each topic into numpy arrays (held once, not copied: the Series share them).
Times are ``timestamp`` (boot time, us) from the log's own start (pyulog ``start_timestamp``, the
file header) to its end (see ``_time_base``); initial samples a little before the start keep their
(negative) times; samples stamped far outside (zero-stamped, latched or epoch-stamped topics) are
dropped and counted in ``meta["samples_outside_log_time"]``. Topics with several instances are
named ``topic`` (instance 0) and ``topic[i]``.
"""
from __future__ import annotations

import contextlib
import io
import mmap
import os
import struct

import numpy as np

from heliflight.analysis.series import LogData, Series, Signal, Signals, signal_from
from heliflight.frames import euler_from_quaternion

# PX4 vehicle_status.nav_state (msg/VehicleStatus.msg)
NAV_STATE = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
             10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STAB", 17: "AUTO_TAKEOFF",
             18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET", 20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF"}
ARMED = 2  # vehicle_status.arming_state ARMING_STATE_ARMED (PX4 <= 1.13: 2; newer also 2)


class MissingDependency(RuntimeError):
    pass


def load_ulog(path: str, progress: bool = False) -> LogData:
    try:
        from pyulog import ULog
    except ImportError:
        raise MissingDependency(f"{path}: reading ULog needs pyulog: pip install 'heliflight[ulog]'") from None
    size = os.path.getsize(path)
    log = LogData(path=path, format="ulog", file_size=size)
    with contextlib.redirect_stdout(io.StringIO()) as said:  # pyulog prints its complaints
        ulog = ULog(path)
    complete_bytes, trunc = _framing_check(path, size)
    t0, t_last = _time_base(ulog)
    t_end = (t_last - t0) * 1e-6
    n = dropped = 0
    for d in ulog.data_list:
        name = d.name if d.multi_id == 0 else f"{d.name}[{d.multi_id}]"
        ts = d.data["timestamp"].astype(float)
        keep = (ts >= t0 - PLAUSIBLE_US) & (ts <= t_last + PLAUSIBLE_US)
        dropped += int(len(ts) - keep.sum())
        t = (ts[keep] - t0) * 1e-6
        cols = {k: v[keep].astype(float) for k, v in d.data.items() if k != "timestamp" and v.dtype.kind in "iuf"}
        log.series[name] = Series(name, t, cols)
        log.counts[name] = len(t)
        n += len(t)
    log.n_messages = n
    log.t_start_s, log.t_end_s = 0.0, t_end
    log.bytes_read = complete_bytes
    log.meta.update({"start_timestamp_us": int(t0), "msg_info": dict(ulog.msg_info_dict)})
    if dropped:
        log.meta["samples_outside_log_time"] = dropped
    for m in ulog.logged_messages:
        kind = "failsafe" if "failsafe" in m.message.lower() else "statustext"
        log.events.append({"t_s": min(max(-PLAUSIBLE_US * 1e-6, (m.timestamp - t0) * 1e-6), t_end), "kind": kind, "message": m.message,
                           "data": {"level": m.log_level_str()}})
    _status_events(log)
    log.events.sort(key=lambda e: e["t_s"])
    problems = []
    if trunc:
        problems.append(f"{trunc}, after t={t_end:.3f} s")
    if ulog.file_corruption:
        note = " ".join(said.getvalue().split())[:200]
        problems.append("file corruption detected by pyulog (corrupt messages skipped)" + (f": {note}" if note else ""))
    if problems:
        log.problem = "; ".join(problems)
        log.complete = False
    log.signals = ulog_signals(log)
    return log


PLAUSIBLE_US = 10e6  # topics start and stop within seconds of the header's start and of each other


def _time_base(ulog) -> tuple[float, float]:
    """(start, end) in boot microseconds. Start: the file header's timestamp (pyulog
    ``start_timestamp``). End: the newest sample of the topics that end together; pyulog's
    ``last_timestamp`` (newest of any sample) is taken only when no stream disagrees, since one
    latched or epoch-stamped topic would stretch it by hours or decades."""
    t0 = float(ulog.start_timestamp)
    ends = sorted(float(d.data["timestamp"][-1]) for d in ulog.data_list
                  if len(d.data["timestamp"]) >= 2 and d.data["timestamp"][-1] >= t0)
    if not ends:
        return t0, max(t0, float(ulog.last_timestamp))
    median = ends[len(ends) // 2]
    return t0, max(e for e in ends if e <= median + PLAUSIBLE_US)


def _framing_check(path: str, size: int) -> tuple[int, str | None]:
    """Walk the ULog message framing (16-byte header, then u16 size, u8 type, payload) to find
    where the last complete message ends: (bytes, problem or None)."""
    if size < 16:
        return 0, f"truncated header ({size} of 16 bytes)"
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        pos = 16
        unpack = struct.Struct("<H").unpack_from
        while pos + 3 <= size:
            end = pos + 3 + unpack(buf, pos)[0]
            if end > size:
                return pos, f"truncated message at byte {pos} (needs {end - pos} bytes, {size - pos} left)"
            pos = end
        if pos < size:
            return pos, f"truncated message header at byte {pos}"
    return pos, None


def _status_events(log: LogData) -> None:
    vs = log.series.get("vehicle_status")
    if vs is None:
        return
    prev = {"nav_state": None, "arming_state": None, "failsafe": None}
    for i, t in enumerate(vs.t_s):
        t = float(t)
        if "nav_state" in vs.cols:
            ns = int(vs["nav_state"][i])
            if ns != prev["nav_state"]:
                mode = NAV_STATE.get(ns, f"NAV_STATE({ns})")
                log.events.append({"t_s": t, "kind": "mode", "message": mode, "data": {"mode": mode, "nav_state": ns}})
                prev["nav_state"] = ns
        if "arming_state" in vs.cols:
            armed = int(vs["arming_state"][i]) == ARMED
            if armed != prev["arming_state"]:
                if prev["arming_state"] is not None or armed:
                    log.events.append({"t_s": t, "kind": "arm" if armed else "disarm",
                                       "message": "armed" if armed else "disarmed", "data": {}})
                prev["arming_state"] = armed
        if "failsafe" in vs.cols:
            fs = bool(vs["failsafe"][i])
            if fs != prev["failsafe"]:
                if fs:
                    log.events.append({"t_s": t, "kind": "failsafe", "message": "PX4 failsafe active", "data": {}})
                elif prev["failsafe"]:
                    log.events.append({"t_s": t, "kind": "info", "message": "PX4 failsafe cleared", "data": {}})
                prev["failsafe"] = fs


def ulog_signals(log: LogData) -> Signals:
    S = log.series.get
    s = Signals()
    s.pos_ned_m = signal_from(S("vehicle_local_position"), ("x", "y", "z"), "xyz", "m")
    s.vel_ned_m_s = signal_from(S("vehicle_local_position"), ("vx", "vy", "vz"), "xyz", "m/s")
    s.ref_pos_ned_m = (signal_from(S("vehicle_local_position_setpoint"), ("x", "y", "z"), "xyz", "m")
                       or signal_from(S("trajectory_setpoint"), ("x", "y", "z"), "xyz", "m"))
    if s.ref_pos_ned_m is not None:  # setpoints may be NaN for unused axes
        ok = np.all(np.isfinite(s.ref_pos_ned_m.values), axis=1)
        s.ref_pos_ned_m = Signal(s.ref_pos_ned_m.t_s[ok], s.ref_pos_ned_m.values[ok], tuple("xyz"), "m") if ok.any() else None
    att = S("vehicle_attitude")
    if att is not None and all(f"q[{i}]" in att.cols for i in range(4)):
        q = np.column_stack([att[f"q[{i}]"] for i in range(4)])
        eul = np.array([euler_from_quaternion(qq) if np.all(np.isfinite(qq)) and np.any(qq) else [np.nan] * 3 for qq in q])
        s.euler_rad = Signal(att.t_s, eul, ("roll", "pitch", "yaw"), "rad")
    s.rates_frd_rad_s = signal_from(S("vehicle_angular_velocity"), ("xyz[0]", "xyz[1]", "xyz[2]"), "pqr", "rad/s")
    sc = S("sensor_combined")
    s.gyro_rad_s = signal_from(sc, ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"), "xyz", "rad/s")
    s.accel_m_s2 = signal_from(sc, ("accelerometer_m_s2[0]", "accelerometer_m_s2[1]", "accelerometer_m_s2[2]"), "xyz", "m/s^2")
    ao = S("actuator_outputs")
    if ao is not None:
        chans = [f"output[{i}]" for i in range(16) if f"output[{i}]" in ao.cols and np.any(ao.cols[f"output[{i}]"] != 0)]
        s.inputs = signal_from(ao, chans, chans, "PWM us") if chans else None
    return s
