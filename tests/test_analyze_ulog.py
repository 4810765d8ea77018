"""PX4 ULog reader (pyulog) on the real PX4 sample log, truncated and corrupt copies."""
from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from heliflight.analysis.metrics import compute_metrics
from heliflight.analysis.readers import LogFormatError, load_log

DATA = Path(__file__).parent / "data"
ULG = DATA / "px4_sample_log_small.ulg"


def _walk(raw: bytes) -> list[tuple[int, int]]:
    """(offset, type) of every complete ULog message, from the spec's framing (16-byte header,
    then u16 size, u8 type, payload): an independent check of the reader's truncation point."""
    out, pos = [], 16
    while pos + 3 <= len(raw):
        size, typ = struct.unpack_from("<HB", raw, pos)
        if pos + 3 + size > len(raw):
            break
        out.append((pos, typ))
        pos += 3 + size
    return out


def test_real_ulog_metrics() -> None:
    log = load_log(str(ULG))
    assert log.format == "ulog" and log.complete and log.problem is None
    m = compute_metrics(log)
    raw = ULG.read_bytes()
    n_data = sum(1 for _, t in _walk(raw) if t == ord("D"))
    # every data message became a sample, except those stamped outside the log's time
    # (a latched 'mission' topic at 1194 s, a setpoint from 1.4 s, long before the header's start)
    assert m["n_messages"] + log.meta["samples_outside_log_time"] == n_data
    sc = log.series["sensor_combined"]
    assert m["message_rates_hz"]["sensor_combined"] == pytest.approx((len(sc) - 1) / (sc.t_s[-1] - sc.t_s[0]))
    assert 150 < m["message_rates_hz"]["sensor_combined"] < 250
    assert [a["armed"] for a in m["arming"]] == [True, False]
    assert m["arming"][1]["t_s"] - m["arming"][0]["t_s"] == pytest.approx(5.609, abs=0.01)
    texts = [e["message"] for e in m["events"] if e["kind"] == "statustext"]
    assert texts == ["[commander] Takeoff detected", "[commander] Landing detected", "[commander] Disarmed by landing"]
    assert m["modes"][0]["mode"] == "MANUAL"
    # header start (pyulog start_timestamp 20.309 s) to the newest sample of the streaming topics
    assert m["duration_s"] == pytest.approx((26_826_731 - 20_309_082) * 1e-6, abs=0.005)
    g = log.signals.gyro_rad_s.values
    assert m["vibration"]["gyro"]["axes"]["x"]["std"] == pytest.approx(np.std(g[:, 0]))


def test_truncated_ulog_partial(tmp_path: Path) -> None:
    raw = ULG.read_bytes()
    cut = 400_000
    (tmp_path / "cut.ulg").write_bytes(raw[:cut])
    log = load_log(str(tmp_path / "cut.ulg"))
    msgs = _walk(raw[:cut])
    last_end = msgs[-1][0] + 3 + struct.unpack_from("<H", raw, msgs[-1][0])[0]
    assert not log.complete and f"truncated message at byte {last_end}" in log.problem
    assert log.bytes_read == last_end
    assert 0 < log.t_end_s < 7.0
    assert "recovered" in log.recovered_message() and "cut.ulg" in log.recovered_message()
    m = compute_metrics(log)
    assert m["complete"] is False and m["duration_s"] == pytest.approx(log.t_end_s)


def test_corrupt_ulog_reports(tmp_path: Path) -> None:
    raw = bytearray(ULG.read_bytes())
    raw[300_000:300_050] = b"\xaa" * 50
    (tmp_path / "bad.ulg").write_bytes(bytes(raw))
    log = load_log(str(tmp_path / "bad.ulg"))
    assert not log.complete and "corrupt" in log.problem
    assert log.n_messages > 10_000


def test_ulog_header_only_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "h.ulg").write_bytes(ULG.read_bytes()[:3000])
    with pytest.raises(LogFormatError, match="nothing recovered"):
        load_log(str(tmp_path / "h.ulg"))


def test_missing_pyulog_is_a_clear_error(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyulog", None)  # as if the optional extra were not installed
    with pytest.raises(LogFormatError, match=r"pip install 'heliflight\[ulog\]'"):
        load_log(str(ULG))


@pytest.mark.parametrize("stamp", ["zero", "epoch"])
def test_ulog_time_base_ignores_odd_topics(tmp_path: Path, stamp: str) -> None:
    """A topic stamped 0 or in Unix-epoch microseconds leaves the log's start and end alone."""
    from pyulog import ULog

    ref = load_log(str(ULG))
    ulog = ULog(str(ULG))
    for d in ulog.data_list:
        if d.name in ("airspeed", "ekf2_timestamps"):
            ts = d.data["timestamp"]
            d.data["timestamp"] = np.zeros_like(ts) if stamp == "zero" else ts + np.uint64(1_700_000_000_000_000)
    path = tmp_path / f"{stamp}.ulg"
    ulog.write_ulog(str(path))
    log = load_log(str(path))
    m = compute_metrics(log)
    assert m["duration_s"] == pytest.approx(ref.t_end_s, abs=0.01)
    assert all(-0.1 <= e["t_s"] <= log.t_end_s for e in m["events"])
    assert len(log.series["airspeed"]) == 0 and log.meta["samples_outside_log_time"] > 595
