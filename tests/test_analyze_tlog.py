"""MAVLink .tlog reader and metrics: synthetic tlogs from pymavlink's real encoder (with
deliberately dropped sequence numbers), the real MAVProxy tlog, truncated and corrupt copies."""
from __future__ import annotations

import io
import math
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v10 import ardupilotmega as mav1
from pymavlink.dialects.v20 import ardupilotmega as mav2

from heliflight.analysis.metrics import compute_metrics
from heliflight.analysis.readers import LogFormatError, load_log

DATA = Path(__file__).parent / "data"
T0_US = 1_797_000_000_000_000
GUIDED, LAND = 4, 9  # ArduCopter custom modes
ARMED = mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class TlogWriter:
    """Writes entries as MAVProxy does: 8-byte big-endian UNIX time in us, then the packet."""

    def __init__(self, path: Path) -> None:
        self.f = open(path, "wb")
        self.offsets: list[int] = []  # start of each written entry
        self.written: dict[str, int] = {}

    def write(self, t_us: int, mav, msg, drop: bool = False) -> None:
        mav.file = io.BytesIO()
        mav.send(msg)  # pymavlink's real encoder; the sequence number advances even if dropped
        pkt = mav.file.getvalue()
        if drop:
            return
        self.offsets.append(self.f.tell())
        self.f.write(struct.pack(">Q", t_us) + pkt)
        self.written[msg.get_type()] = self.written.get(msg.get_type(), 0) + 1

    def close(self) -> None:
        self.f.close()


def make_tlog(path: Path) -> dict:
    """20 s of a helicopter: 10 Hz attitude/position/target/servos, 50 Hz RAW_IMU with a 7 Hz
    gyro line, 1 Hz heartbeats (GUIDED, then LAND at 10 s; armed 2..18 s), statustexts; and a
    MAVLink-1 GCS heartbeat. Drops 9 vehicle packets and 2 GCS packets."""
    veh = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mav1.MAVLink(None, srcSystem=255, srcComponent=190)
    w = TlogWriter(path)
    drop_servo = {17, 18, 19, 60, 133}  # servo packets dropped (5 sequence gaps of 1)
    drop_imu = {40, 41, 500, 777}
    rng = np.random.default_rng(1)
    pos, ref, t_pos = [], [], []
    n_servo = n_imu = 0
    for k in range(1000):  # 50 Hz base tick
        t = k * 0.02
        t_us = T0_US + k * 20_000
        if k % 50 == 0:
            armed = 2.0 <= t < 18.0
            w.write(t_us, veh, mav2.MAVLink_heartbeat_message(
                mav2.MAV_TYPE_HELICOPTER, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                ARMED if armed else mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED if t < 10 else LAND,
                mav2.MAV_STATE_ACTIVE, 3))
            w.write(t_us, gcs, mav1.MAVLink_heartbeat_message(mav1.MAV_TYPE_GCS, mav1.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
                    drop=k // 50 in (4, 11))
        if k == 250:
            w.write(t_us, veh, mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_CRITICAL, b"Radio Failsafe"))
        if k == 300:
            w.write(t_us, veh, mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_INFO, b"Hello heli"))
        gx = 100.0 * math.sin(2 * math.pi * 7.0 * t)  # mrad/s
        w.write(t_us, veh, mav2.MAVLink_raw_imu_message(k * 20_000, 0, 0, -1000, int(gx), 0, 0, 0, 0, 0),
                drop=n_imu in drop_imu)
        n_imu += 1
        if k % 5 == 0:
            w.write(t_us, veh, mav2.MAVLink_attitude_message(k * 20, 0.1 * math.sin(t), -0.05, 0.3, 0.0, 0.0, 0.0))
            p = np.array([math.sin(0.3 * t), 0.5 * t, -5.0 + 0.1 * rng.standard_normal()])
            r = np.array([math.sin(0.3 * t) + 0.2, 0.5 * t, -5.0])
            w.write(t_us, veh, mav2.MAVLink_local_position_ned_message(k * 20, *p, 0.0, 0.5, 0.0))
            w.write(t_us, veh, mav2.MAVLink_position_target_local_ned_message(
                k * 20, mav2.MAV_FRAME_LOCAL_NED, 0xFF8, *r, 0, 0, 0, 0, 0, 0, 0, 0))
            pos.append(p)
            ref.append(r)
            t_pos.append(t)
            w.write(t_us, veh, mav2.MAVLink_servo_output_raw_message(k * 20_000, 0, 1500, 1520, 1480, 1600, 0, 0, 0, 1900),
                    drop=n_servo in drop_servo)
            n_servo += 1
    w.close()
    return {"pos": np.array(pos, np.float32).astype(float), "ref": np.array(ref, np.float32).astype(float),
            "lost_vehicle": len(drop_servo) + len(drop_imu), "lost_gcs": 2, "writer": w}


def test_synthetic_tlog_metrics(tmp_path: Path) -> None:
    info = make_tlog(tmp_path / "syn.tlog")
    log = load_log(str(tmp_path / "syn.tlog"))
    assert log.format == "tlog" and log.complete and log.problem is None
    assert log.counts == info["writer"].written
    m = compute_metrics(log)
    assert m["format"] == "tlog"
    assert m["duration_s"] == pytest.approx(19.98, abs=1e-9)
    # packet loss from the deliberately dropped sequence numbers
    pl = m["packet_loss"]
    assert pl["per_source"]["1/1"]["lost"] == info["lost_vehicle"]
    assert pl["per_source"]["255/190"]["lost"] == info["lost_gcs"]
    # the headline is the vehicle's loss (the GCS numbers its packets across all its links)
    assert pl["source"] == "1/1" and pl["lost"] == info["lost_vehicle"]
    rx = pl["per_source"]["1/1"]["received"]
    assert pl["received"] == rx and rx + pl["per_source"]["255/190"]["received"] == sum(info["writer"].written.values())
    assert pl["loss_pct"] == pytest.approx(100 * pl["lost"] / (rx + pl["lost"]))
    # rates: 10 Hz attitude, 1 Hz heartbeat (two sources), 50 Hz IMU
    assert m["message_rates_hz"]["ATTITUDE"] == pytest.approx(10.0, rel=1e-6)
    assert m["message_rates_hz"]["RAW_IMU"] == pytest.approx(50.0, rel=0.01)
    # mode timeline, arming, failsafe and statustext events
    assert [x["mode"] for x in m["modes"]] == ["GUIDED", "LAND"]
    assert m["modes"][1]["t_s"] == pytest.approx(10.0)
    assert m["arming"] == [{"t_s": pytest.approx(2.0), "armed": True}, {"t_s": pytest.approx(18.0), "armed": False}]
    kinds = {(e["kind"], e["message"]) for e in m["events"]}
    assert ("failsafe", "Radio Failsafe") in kinds and ("statustext", "Hello heli") in kinds
    # tracking error against POSITION_TARGET_LOCAL_NED, independently from the raw arrays
    err = info["pos"] - info["ref"]
    for k, a in enumerate("xyz"):
        assert m["rms_error_m"][a] == pytest.approx(np.sqrt(np.mean(err[:, k] ** 2)), rel=1e-9, abs=1e-12)
        assert m["max_error_m"][a] == pytest.approx(np.max(np.abs(err[:, k])), rel=1e-9, abs=1e-12)
    assert m["rms_error_m"]["x"] == pytest.approx(0.2, abs=1e-6)
    # vibration: the 7 Hz gyro line
    assert m["vibration"]["gyro"]["axes"]["x"]["peak_hz"] == pytest.approx(7.0, abs=0.3)
    assert m["actuators"]["servo4"]["max"] == 1600 and m["actuators"]["servo8"]["min"] == 1900


def test_truncated_tlog_partial(tmp_path: Path) -> None:
    info = make_tlog(tmp_path / "syn.tlog")
    raw = (tmp_path / "syn.tlog").read_bytes()
    offs = info["writer"].offsets
    cut = offs[len(offs) // 2] + 13  # inside an entry
    (tmp_path / "cut.tlog").write_bytes(raw[:cut])
    log = load_log(str(tmp_path / "cut.tlog"))
    assert not log.complete
    assert log.n_messages == len(offs) // 2
    assert "truncated packet at byte" in log.problem and "after t=" in log.problem
    msg = log.recovered_message()
    assert str(tmp_path / "cut.tlog") in msg and f"up to t={log.t_end_s:.3f} s" in msg
    assert 9.0 < log.t_end_s < 11.0
    m = compute_metrics(log)
    assert m["complete"] is False and m["duration_s"] == pytest.approx(log.t_end_s)


def test_corrupt_tlog_resyncs(tmp_path: Path) -> None:
    info = make_tlog(tmp_path / "syn.tlog")
    raw = bytearray((tmp_path / "syn.tlog").read_bytes())
    offs = info["writer"].offsets
    i = len(offs) // 3
    raw[offs[i] + 9: offs[i + 2] + 5] = b"\x00" * (offs[i + 2] + 5 - offs[i] - 9)  # two entries and a bit destroyed
    (tmp_path / "bad.tlog").write_bytes(bytes(raw))
    log = load_log(str(tmp_path / "bad.tlog"))
    assert not log.complete and "corrupt region" in log.problem
    assert log.n_corrupt == 1
    assert log.n_messages == len(offs) - 3  # everything after the damage is read again
    assert log.t_end_s == pytest.approx(19.98)


def test_real_mavproxy_tlog_matches_pymavlink(tmp_path: Path) -> None:
    path = str(DATA / "ardupilot_heli_sitl_flight.tlog")
    log = load_log(path)
    # independent: pymavlink's own log reader
    conn = mavutil.mavlink_connection(path)
    counts: dict[str, int] = {}
    first = last = None
    while (msg := conn.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            continue
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        first = msg._timestamp if first is None else first
        last = msg._timestamp
    assert log.counts == counts
    m = compute_metrics(log)
    assert m["duration_s"] == pytest.approx(last - first, abs=1e-5)
    assert [x["mode"] for x in m["modes"]] == ["STABILIZE", "GUIDED", "LAND"]
    assert [a["armed"] for a in m["arming"]] == [True, False]
    att = log.series["ATTITUDE"]
    assert m["message_rates_hz"]["ATTITUDE"] == pytest.approx((len(att) - 1) / (att.t_s[-1] - att.t_s[0]))
    assert sum(v["received"] for v in m["packet_loss"]["per_source"].values()) == sum(counts.values())
    assert m["attitude_extremes_rad"]["roll_max_abs"] == pytest.approx(np.max(np.abs(att["roll"])))


def test_garbage_is_a_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "noise.tlog"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(LogFormatError) as exc:
        load_log(str(p))
    assert str(p) in str(exc.value)
    shutil.copy(DATA / "ardupilot_heli_sitl_flight.tlog", tmp_path / "x.tlog")
    (tmp_path / "x.tlog").write_bytes((tmp_path / "x.tlog").read_bytes()[:5])
    with pytest.raises(LogFormatError, match="x.tlog"):
        load_log(str(tmp_path / "x.tlog"))


def test_zero_position_target_on_guided_entry_ignored(tmp_path: Path) -> None:
    """ArduCopter reports POSITION_TARGET_LOCAL_NED (0, 0, 0) on GUIDED entry: not a 15 m error."""
    veh = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    w = TlogWriter(tmp_path / "g.tlog")
    w.write(T0_US, veh, mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_HELICOPTER, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                       ARMED, GUIDED, mav2.MAV_STATE_ACTIVE, 3))
    for k in range(50):
        t_us = T0_US + k * 100_000
        w.write(t_us, veh, mav2.MAVLink_local_position_ned_message(k * 100, 10.0, 5.0, -10.0, 0, 0, 0))
        target = (0.0, 0.0, 0.0) if k < 3 else (10.1, 5.0, -10.0)
        mask = 0xFF8 if k != 10 else 0xFFF  # one velocity-only sample: position ignored
        w.write(t_us, veh, mav2.MAVLink_position_target_local_ned_message(
            k * 100, mav2.MAV_FRAME_LOCAL_NED, mask, *target, 0, 0, 0, 0, 0, 0, 0, 0))
    w.close()
    m = compute_metrics(load_log(str(tmp_path / "g.tlog")))
    assert m["max_error_m"]["x"] == pytest.approx(0.1, abs=1e-4)
    assert m["max_error_m"]["z"] == pytest.approx(0.0, abs=1e-4)
