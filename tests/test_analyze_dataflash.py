"""DataFlash (.bin) reader: a log built here from the format's published definition (FMT
messages, ArduPilot AP_Logger LogStructure.h), the real TradHeli SITL log, truncated and corrupt
copies. pymavlink's DFReader is the independent decoder."""
from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader

from heliflight.analysis.metrics import compute_metrics
from heliflight.analysis.readers import load_log

DATA = Path(__file__).parent / "data"
HEAD = b"\xa3\x95"
STRUCT = {"B": "B", "b": "b", "H": "H", "h": "h", "I": "I", "i": "i", "f": "f", "d": "d", "Q": "Q", "q": "q",
          "n": "4s", "N": "16s", "Z": "64s", "M": "B", "L": "i", "c": "h", "e": "i"}


class DFWriter:
    def __init__(self, path: Path) -> None:
        self.f = open(path, "wb")
        self.types: dict[str, tuple[int, str]] = {}
        self.offsets: list[int] = []
        self.names: list[str] = []
        self.count: dict[str, int] = {}
        self._emit(128, "<BB4s16s64s", (128, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns"), "FMT")

    def fmt(self, type_id: int, name: str, fmt: str, cols: str) -> None:
        length = 3 + struct.calcsize("<" + "".join(STRUCT[c] for c in fmt))
        self._emit(128, "<BB4s16s64s", (type_id, length, name.encode(), fmt.encode(), cols.encode()), "FMT")
        self.types[name] = (type_id, "<" + "".join(STRUCT[c] for c in fmt))

    def write(self, name: str, *values) -> None:
        tid, st = self.types[name]
        self._emit(tid, st, values, name)

    def _emit(self, tid: int, st: str, values, name: str) -> None:
        self.offsets.append(self.f.tell())
        self.names.append(name)
        self.f.write(HEAD + bytes([tid]) + struct.pack(st, *values))
        self.count[name] = self.count.get(name, 0) + 1

    def close(self) -> None:
        self.f.close()


def make_bin(path: Path) -> dict:
    """10 s: ATT, XKF1 and PSCN/E/D at 10 Hz (known position error), IMU at 100 Hz with an 18 Hz
    gyro line, RCOU, POS with scaled fields, MODE GUIDED -> LAND, ARM, ERR, MSG."""
    w = DFWriter(path)
    w.fmt(129, "ATT", "Qfff", "TimeUS,Roll,Pitch,Yaw")
    w.fmt(130, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
    w.fmt(131, "MSG", "QZ", "TimeUS,Message")
    w.fmt(132, "IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    w.fmt(133, "XKF1", "QBffffff", "TimeUS,C,PN,PE,PD,VN,VE,VD")
    for ax in "NED":
        w.fmt(134 + "NED".index(ax), f"PSC{ax}", "Qff", f"TimeUS,TP{ax},P{ax}")
    w.fmt(137, "RCOU", "QHHHH", "TimeUS,C1,C2,C3,C4")
    w.fmt(138, "ARM", "QB", "TimeUS,ArmState")
    w.fmt(139, "ERR", "QBB", "TimeUS,Subsys,ECode")
    w.fmt(140, "POS", "QLLe", "TimeUS,Lat,Lng,Alt")
    boot_us = 30_000_000
    w.write("MSG", boot_us, b"ArduCopter V4.5.7 (test)")
    w.write("MODE", boot_us, 4, 4, 1)
    w.write("ARM", boot_us + 500_000, 1)
    rng = np.random.default_rng(3)
    pos, ref, roll = [], [], []
    for k in range(1000):
        t_us = boot_us + k * 10_000
        t = k * 0.01
        w.write("IMU", t_us, 0, 0.2 * math.sin(2 * math.pi * 18 * t), 0.0, 0.0, 0.0, 0.0, -9.81)
        w.write("IMU", t_us, 1, 9.0, 9.0, 9.0, 0.0, 0.0, -9.81)  # second IMU: must not be mixed in
        if k % 10 == 0:
            r = 20.0 * math.sin(0.5 * t)
            w.write("ATT", t_us, r, 5.0, 90.0)
            roll.append(r)
            p = np.array([t, 0.3 * t, -5.0]) + rng.normal(0, 0.1, 3)
            tp = np.array([t, 0.3 * t, -5.0])
            w.write("XKF1", t_us, 0, *p, 1.0, 0.3, 0.0)
            w.write("XKF1", t_us, 1, *(p + 50.0), 1.0, 0.3, 0.0)  # EKF core 1: ignored
            for i, ax in enumerate("NED"):
                w.write(f"PSC{ax}", t_us, tp[i], p[i])
            pos.append(p)
            ref.append(tp)
            w.write("RCOU", t_us, 1500, 1400 + k // 10, 1600, 1000 if k < 500 else 1900)
            w.write("POS", t_us, -353632621, 1491652374, 58400)
        if k == 600:
            w.write("MODE", t_us, 9, 9, 2)
            w.write("ERR", t_us, 5, 1)
            w.write("MSG", t_us, b"Radio Failsafe")
        if k == 950:
            w.write("ARM", t_us, 0)
    w.close()
    return {"pos": np.array(pos, np.float32).astype(float), "ref": np.array(ref, np.float32).astype(float),
            "roll_deg": np.array(roll, np.float32), "writer": w}


def dfreader_counts(path: str) -> dict[str, int]:
    r = DFReader.DFReader_binary(path)
    counts: dict[str, int] = {}
    while (m := r.recv_msg()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    return counts


def test_built_dataflash_metrics(tmp_path: Path) -> None:
    info = make_bin(tmp_path / "syn.bin")
    path = str(tmp_path / "syn.bin")
    log = load_log(path)
    assert log.format == "dataflash" and log.complete
    assert log.counts == info["writer"].count
    indep = dfreader_counts(path)
    assert {k: v for k, v in log.counts.items() if k != "FMT"} == {k: v for k, v in indep.items() if k != "FMT"}
    m = compute_metrics(log)
    assert m["format"] == "dataflash"
    assert m["duration_s"] == pytest.approx(9.99)
    assert m["message_rates_hz"]["ATT"] == pytest.approx(10.0)
    assert m["message_rates_hz"]["IMU"] == pytest.approx((2000 - 1) / 9.99)  # two instances
    assert [x["mode"] for x in m["modes"]] == ["GUIDED", "LAND"] and m["modes"][1]["t_s"] == pytest.approx(6.0)
    assert m["arming"] == [{"t_s": pytest.approx(0.5), "armed": True}, {"t_s": pytest.approx(9.5), "armed": False}]
    fs = [e for e in m["events"] if e["kind"] == "failsafe"]
    assert {e["message"] for e in fs} == {"Radio Failsafe", "ERR radio failsafe code 1"}
    err = info["pos"] - info["ref"]
    for k, a in enumerate("xyz"):
        assert m["rms_error_m"][a] == pytest.approx(np.sqrt(np.mean(err[:, k] ** 2)), rel=1e-9)
    # per segment (flight modes): LAND from 6 s
    land = err[60:]
    assert m["segments"][1]["name"] == "LAND"
    assert m["segments"][1]["rms_error_m"]["x"] == pytest.approx(np.sqrt(np.mean(land[:, 0] ** 2)), rel=1e-9)
    assert m["attitude_extremes_rad"]["roll_max_abs"] == pytest.approx(math.radians(np.max(np.abs(info["roll_deg"]))), rel=1e-6)
    assert m["vibration"]["gyro"]["axes"]["x"]["peak_hz"] == pytest.approx(18.0, abs=0.5)
    assert m["vibration"]["gyro"]["sample_rate_hz"] == pytest.approx(100.0)
    assert m["actuators"]["C2"]["min"] == 1400 and m["actuators"]["C2"]["max"] == 1499
    # scaled formats: L = 1e-7 deg, e = 0.01
    gps = log.series["POS"]
    assert gps["Lat"][0] == pytest.approx(-35.3632621) and gps["Alt"][0] == pytest.approx(584.0)


def test_truncated_and_corrupt_dataflash(tmp_path: Path) -> None:
    info = make_bin(tmp_path / "syn.bin")
    raw = (tmp_path / "syn.bin").read_bytes()
    offs = info["writer"].offsets
    cut = offs[len(offs) // 2] + 7
    (tmp_path / "cut.bin").write_bytes(raw[:cut])
    log = load_log(str(tmp_path / "cut.bin"))
    assert not log.complete and "truncated message at byte" in log.problem and "after t=" in log.problem
    assert log.n_messages == len(offs) // 2
    assert f"up to t={log.t_end_s:.3f} s" in log.recovered_message()
    assert 4.0 < log.t_end_s < 6.0
    bad = bytearray(raw)
    i = len(offs) // 3
    bad[offs[i]: offs[i + 4]] = b"\x55" * (offs[i + 4] - offs[i])
    (tmp_path / "bad.bin").write_bytes(bytes(bad))
    log = load_log(str(tmp_path / "bad.bin"))
    assert not log.complete and "corrupt region" in log.problem and log.n_corrupt == 1
    assert log.n_messages == len(offs) - 4


def test_real_heli_dataflash_matches_dfreader() -> None:
    path = str(DATA / "ardupilot_heli_sitl_flight.bin")
    log = load_log(path)
    assert log.counts == dfreader_counts(path)
    # the real log ends inside a message: reported, everything before it kept
    assert not log.complete and "truncated message at byte 3477476" in log.problem
    m = compute_metrics(log)
    assert [x["mode"] for x in m["modes"]] == ["GUIDED", "LAND"]
    assert m["n_statustexts"] == log.counts["MSG"]
    r = DFReader.DFReader_binary(path)
    rolls, t_first, t_last = [], None, None
    while (msg := r.recv_msg()) is not None:
        if msg.get_type() == "ATT":
            rolls.append(msg.Roll)
        if hasattr(msg, "TimeUS") and msg.TimeUS > 0:
            t_first = msg.TimeUS if t_first is None else min(t_first, msg.TimeUS)
            t_last = msg.TimeUS if t_last is None else max(t_last, msg.TimeUS)
    assert m["attitude_extremes_rad"]["roll_max_abs"] == pytest.approx(math.radians(max(abs(x) for x in rolls)))
    assert m["duration_s"] == pytest.approx((t_last - t_first) * 1e-6)
    assert m["rms_error_m"]["z"] > 0  # position-controller targets exist in this GUIDED flight


def test_overwritten_blocks_do_not_stretch_time(tmp_path: Path) -> None:
    """Messages of an older, overwritten log (and garbage stamps) in the middle: dropped with a warning."""
    info = make_bin(tmp_path / "syn.bin")
    raw = bytearray((tmp_path / "syn.bin").read_bytes())
    w = info["writer"]
    att = [o for o, name in zip(w.offsets, w.names) if name == "ATT"]
    for o, t_us in zip(att[40:45], (18_000_000_000_000_000, 9_000_000_000, 9_000_100_000, 9_000_200_000, 200_000_000)):
        struct.pack_into("<Q", raw, o + 3, t_us)
    (tmp_path / "over.bin").write_bytes(bytes(raw))
    log = load_log(str(tmp_path / "over.bin"))
    m = compute_metrics(log)
    assert m["duration_s"] == pytest.approx(9.99, abs=1e-6)
    assert "5 message(s) with implausible time stamps dropped" in log.problem
    assert len(log.series["ATT"]) == 95
    assert np.all(np.diff(log.series["ATT"].t_s) > 0)

