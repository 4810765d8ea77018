"""Reader for MAVLink telemetry logs (.tlog, MAVProxy / QGroundControl).

Each entry is an 8-byte big-endian microsecond UNIX timestamp followed by one MAVLink 1 or 2
packet. Framing is done here (so truncation and corruption are located to the byte); packets are
decoded by pymavlink's generated ardupilotmega dialect (a superset of common), CRC-checked.
Packet loss comes from sequence-number gaps per (system, component).
"""
from __future__ import annotations

import struct

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from heliflight.analysis.series import LogData, Progress, load_mapped, Signal, Signals, SeriesBuilder, signal_from

TS = struct.Struct(">Q")
STX_V1, STX_V2 = 0xFE, 0xFD
MAX_GAP_US = 7 * 86400 * 1_000_000  # a timestamp jump beyond this means we are not on an entry
_NO_FIELDS = object()


def packet_length(buf, pos: int, size: int) -> int | None:
    """Length of the MAVLink packet starting at ``pos`` (None if no STX or header cut)."""
    if pos + 3 > size:
        return None
    stx = buf[pos]
    if stx == STX_V2:
        return 12 + buf[pos + 1] + (13 if buf[pos + 2] & 0x01 else 0)
    if stx == STX_V1:
        return 8 + buf[pos + 1]
    return None


def _numeric_layout(msg) -> list[tuple[str, str, int]]:
    """(column, attribute, index) for numeric fields; arrays expand to name[i]."""
    out = []
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append((name, name, -1))
        elif isinstance(v, (list, tuple)) and v and isinstance(v[0], (int, float)):
            out.extend((f"{name}[{i}]", name, i) for i in range(len(v)))
    return out


def load_tlog(path: str, progress: bool = False) -> LogData:
    return load_mapped(path, "tlog", _scan, progress)


def _scan(buf, size: int, log: LogData, prog: Progress) -> None:
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    decode = mav.decode
    builder = SeriesBuilder()
    layouts: dict[str, tuple] = {}
    counts: dict[str, int] = {}
    seq_last: dict[tuple[int, int], int] = {}
    seq_stats: dict[tuple[int, int], list[int]] = {}  # received, lost, duplicate
    ev = _EventTracker(log.events)
    pos = 0
    t0_us = None
    t_us_last = 0
    n = 0
    skipped = 0
    bad_regions: list[str] = []
    unknown = 0
    next_report = 1 << 19
    while pos < size:
        if pos + 8 + 3 > size:
            log.problem = f"truncated entry at byte {pos} (file ends inside a timestamp/header)"
            break
        t_us = TS.unpack_from(buf, pos)[0]
        plen = packet_length(buf, pos + 8, size)
        ok_time = t0_us is None or abs(t_us - t_us_last) < MAX_GAP_US
        if plen is not None and ok_time and pos + 8 + plen > size:
            log.problem = f"truncated packet at byte {pos} (needs {8 + plen} bytes, {size - pos} left)"
            break
        msg = None
        if plen is not None and ok_time:
            try:
                msg = decode(bytearray(buf[pos + 8: pos + 8 + plen]))
            except mavlink.MAVError as exc:
                if "unknown MAVLink message ID" in str(exc):
                    unknown += 1
                    pos += 8 + plen
                    continue
                msg = None
        if msg is None:  # corrupt: resynchronise on the next plausible entry
            start = pos
            pos = _resync(buf, pos + 1, size, t_us_last, decode)
            skipped += pos - start
            bad_regions.append(f"{pos - start} bytes at byte {start}")
            log.n_corrupt += 1
            continue
        pos += 8 + plen
        if t0_us is None:
            t0_us = t_us
        t_us_last = t_us
        t = (t_us - t0_us) * 1e-6
        n += 1
        mtype = msg._type
        counts[mtype] = counts.get(mtype, 0) + 1
        hdr = msg._header
        key = (hdr.srcSystem, hdr.srcComponent)
        last = seq_last.get(key)
        st = seq_stats.setdefault(key, [0, 0, 0])
        st[0] += 1
        if last is not None:
            gap = (hdr.seq - last) & 0xFF
            if gap == 0:
                st[2] += 1
            else:
                st[1] += gap - 1
        seq_last[key] = hdr.seq
        lay = layouts.get(mtype)
        if lay is None:
            fields = _numeric_layout(msg)
            tcol, cols = builder.table(mtype, [c for c, _, _ in fields]) if fields else (None, None)
            lay = layouts[mtype] = (fields, tcol, cols)
        fields, tcol, cols = lay
        if tcol is not None:
            tcol.append(t)
            for (c, attr, i), arr in zip(fields, cols):
                v = getattr(msg, attr)
                arr.append(v if i < 0 else v[i])
        if mtype in _EVENT_TYPES:
            ev.handle(t, msg)
        if pos >= next_report:
            prog(pos)
            next_report = pos + (1 << 19)
    prog.close()
    log.bytes_read = pos
    log.n_messages = n
    log.counts = counts
    log.series = builder.build()
    log.t_start_s = 0.0
    log.t_end_s = (t_us_last - t0_us) * 1e-6 if t0_us is not None else 0.0
    log.meta["start_unix_s"] = t0_us * 1e-6 if t0_us is not None else None
    if unknown:
        log.meta["unknown_message_ids"] = unknown
    if bad_regions:
        note = f"{len(bad_regions)} corrupt region(s) skipped ({skipped} bytes; first: {bad_regions[0]})"
        log.problem = note if log.problem is None else f"{log.problem}; {note}"
    if log.problem is not None and log.problem.startswith("truncated"):
        log.problem += f", after t={log.t_end_s:.3f} s"
    log.complete = log.problem is None
    log.packet_loss = _loss_table(seq_stats, ev.vehicle)
    log.signals = tlog_signals(log)


def _resync(buf, pos: int, size: int, t_us_last: int, decode) -> int:
    """Next position whose entry has a plausible timestamp and a packet that decodes."""
    while pos < size - 11:
        i = min((j for j in (buf.find(b"\xfd", pos + 8), buf.find(b"\xfe", pos + 8)) if j >= 0), default=-1)
        if i < 0:
            return size
        cand = i - 8
        t_us = TS.unpack_from(buf, cand)[0]
        plen = packet_length(buf, i, size)
        if plen is not None and (t_us_last == 0 or abs(t_us - t_us_last) < MAX_GAP_US) and i + plen <= size:
            try:
                decode(bytearray(buf[i: i + plen]))
                return cand
            except Exception:  # noqa: BLE001 - any decode failure: keep searching
                pass
        pos = cand + 1
    return size


def _loss_table(stats: dict[tuple[int, int], list[int]], vehicle: tuple[int, int] | None) -> dict:
    """Sequence-gap loss per source ``sys/comp``; the headline is the vehicle's (the first
    non-GCS HEARTBEAT source), since a GCS logs its own packets too and numbers them across all of
    its links (its gaps are not loss on this link). ``source`` says which was counted."""
    per = {}
    for (sysid, compid), (rx, lost, dup) in sorted(stats.items()):
        per[f"{sysid}/{compid}"] = {"received": rx, "lost": lost, "duplicates": dup,
                                    "loss_pct": 100.0 * lost / (rx + lost) if rx + lost else 0.0}
    if vehicle is not None and vehicle in stats:
        src = f"{vehicle[0]}/{vehicle[1]}"
        head = per[src]
        return {"per_source": per, "source": src, "received": head["received"], "lost": head["lost"],
                "loss_pct": head["loss_pct"]}
    rx = sum(v["received"] for v in per.values())
    lost = sum(v["lost"] for v in per.values())
    return {"per_source": per, "source": "all", "received": rx, "lost": lost,
            "loss_pct": 100.0 * lost / (rx + lost) if rx + lost else 0.0}


_EVENT_TYPES = {"HEARTBEAT", "STATUSTEXT"}
MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY = 5, 6


class _EventTracker:
    """Mode changes, arming and failsafes from HEARTBEAT; STATUSTEXT as events."""

    def __init__(self, events: list[dict]) -> None:
        self.events = events
        self.vehicle: tuple[int, int] | None = None
        self.mode: str | None = None
        self.armed: bool | None = None
        self.state: int | None = None

    def handle(self, t: float, msg) -> None:
        if msg._type == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            kind = "failsafe" if "failsafe" in text.lower() else "statustext"
            self.events.append({"t_s": t, "kind": kind, "message": text,
                                "data": {"severity": int(msg.severity), "source": msg.get_srcSystem()}})
            return
        if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.vehicle is None:
            self.vehicle = src
        if src != self.vehicle:
            return
        mode = mavutil.mode_string_v10(msg)
        if mode != self.mode:
            self.events.append({"t_s": t, "kind": "mode", "message": mode,
                                "data": {"mode": mode, "custom_mode": int(msg.custom_mode)}})
            self.mode = mode
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed != self.armed:
            if self.armed is not None or armed:
                self.events.append({"t_s": t, "kind": "arm" if armed else "disarm",
                                    "message": "armed" if armed else "disarmed", "data": {}})
            self.armed = armed
        st = int(msg.system_status)
        if st != self.state:
            if st in (MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY):
                name = "CRITICAL" if st == MAV_STATE_CRITICAL else "EMERGENCY"
                self.events.append({"t_s": t, "kind": "failsafe", "message": f"system status {name}",
                                    "data": {"system_status": st}})
            self.state = st


def tlog_signals(log: LogData) -> Signals:
    S = log.series.get
    s = Signals()
    s.pos_ned_m = signal_from(S("LOCAL_POSITION_NED"), ("x", "y", "z"), "xyz", "m")
    s.vel_ned_m_s = signal_from(S("LOCAL_POSITION_NED"), ("vx", "vy", "vz"), "xyz", "m/s")
    s.ref_pos_ned_m = _position_targets(S("POSITION_TARGET_LOCAL_NED"))
    s.euler_rad = signal_from(S("ATTITUDE"), ("roll", "pitch", "yaw"), ("roll", "pitch", "yaw"), "rad")
    s.rates_frd_rad_s = signal_from(S("ATTITUDE"), ("rollspeed", "pitchspeed", "yawspeed"), "pqr", "rad/s")
    hr = S("HIGHRES_IMU")
    if hr is not None:
        s.gyro_rad_s = signal_from(hr, ("xgyro", "ygyro", "zgyro"), "xyz", "rad/s")
        s.accel_m_s2 = signal_from(hr, ("xacc", "yacc", "zacc"), "xyz", "m/s^2")
    else:
        imu = S("SCALED_IMU") or S("RAW_IMU")
        s.gyro_rad_s = signal_from(imu, ("xgyro", "ygyro", "zgyro"), "xyz", "rad/s", 1e-3)
        s.accel_m_s2 = signal_from(imu, ("xacc", "yacc", "zacc"), "xyz", "m/s^2", 9.80665e-3)
    so = S("SERVO_OUTPUT_RAW")
    if so is not None:
        chans = [f"servo{i}_raw" for i in range(1, 9) if f"servo{i}_raw" in so.cols
                 and np.any(so.cols[f"servo{i}_raw"] > 0)]
        s.inputs = signal_from(so, chans, [c.replace("_raw", "") for c in chans], "PWM us")
    return s


def _position_targets(pt) -> Signal | None:
    """POSITION_TARGET_LOCAL_NED samples that carry a position: the type_mask does not ignore x/y/z
    and the target is not exactly (0, 0, 0), which ArduCopter reports on GUIDED entry and in
    velocity/acceleration control (GCS_Mavlink.cpp send_position_target_local_ned)."""
    sig = signal_from(pt, ("x", "y", "z"), "xyz", "m")
    if sig is None:
        return None
    ok = np.any(sig.values != 0.0, axis=1)
    if "type_mask" in pt.cols:
        ok &= (pt["type_mask"].astype(np.int64) & 0b111) == 0
    return Signal(sig.t_s[ok], sig.values[ok], sig.labels, sig.unit) if ok.any() else None
