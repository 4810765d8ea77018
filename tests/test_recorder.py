"""Flight record: round trip, crash safety (kill -9), truncation and corruption."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from heliflight.recorder import FILE_MAGIC, RecordError, RecordWriter, read_record

FIELDS = ["t_s", "est.pos_ned_m.x", "est.pos_ned_m.y", "est.pos_ned_m.z", "loop.period_s"]


def _write(path: Path, n: int = 200) -> np.ndarray:
    data = np.column_stack([np.arange(n) * 0.01, np.sin(np.arange(n)), np.cos(np.arange(n)),
                            -np.ones(n), np.full(n, 0.01)])
    with RecordWriter(path, FIELDS, {"controller": "bbs-gpio", "u_min_rad": [-1, -1, -1, -1]}) as w:
        w.write_event(0.0, "mode", "OFFBOARD", mode="OFFBOARD")
        for row in data:
            w.write_cycle(row)
        w.write_event(1.5, "failsafe", "telemetry stale", age_s=0.3)
    return data


def test_round_trip(tmp_path: Path) -> None:
    data = _write(tmp_path / "a.hfr")
    rec = read_record(tmp_path / "a.hfr")
    assert rec.complete and rec.problem is None
    assert rec.fields == FIELDS and rec.meta["controller"] == "bbs-gpio"
    np.testing.assert_array_equal(rec.data, data)
    np.testing.assert_array_equal(rec.column("est.pos_ned_m.x"), data[:, 1])
    assert [e["kind"] for e in rec.events] == ["mode", "failsafe"]
    assert rec.events[1]["data"] == {"age_s": 0.3} and rec.events[1]["t_s"] == 1.5


def test_write_cycle_checks_length(tmp_path: Path) -> None:
    with RecordWriter(tmp_path / "b.hfr", FIELDS, {}) as w:
        with pytest.raises(ValueError):
            w.write_cycle([1.0, 2.0])


def test_truncated_record_gives_partial_data(tmp_path: Path) -> None:
    data = _write(tmp_path / "a.hfr")
    raw = (tmp_path / "a.hfr").read_bytes()
    cut = len(raw) - 57 * 50 - 20  # mid-frame, well before the end
    (tmp_path / "t.hfr").write_bytes(raw[:cut])
    rec = read_record(tmp_path / "t.hfr")
    assert not rec.complete
    assert "truncated frame" in rec.problem and "after t=" in rec.problem
    n = len(rec.data)
    assert 100 < n < 200
    np.testing.assert_array_equal(rec.data, data[:n])
    assert f"t={data[n - 1, 0]:.3f} s" in rec.problem


def test_corrupt_byte_loses_one_frame_only(tmp_path: Path) -> None:
    """One flipped byte costs the frame it is in: the reader resynchronises on the next frame."""
    data = _write(tmp_path / "a.hfr")
    raw = bytearray((tmp_path / "a.hfr").read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (tmp_path / "c.hfr").write_bytes(bytes(raw))
    rec = read_record(tmp_path / "c.hfr")
    assert not rec.complete and "1 corrupt region(s) skipped" in rec.problem
    assert len(rec.data) == len(data) - 1
    kept = np.isin(data[:, 0], rec.data[:, 0])
    assert kept.sum() == len(data) - 1
    np.testing.assert_array_equal(rec.data, data[kept])


def test_not_a_record(tmp_path: Path) -> None:
    (tmp_path / "x.hfr").write_bytes(b"hello world" * 10)
    with pytest.raises(RecordError, match="not a heliflight record"):
        read_record(tmp_path / "x.hfr")
    (tmp_path / "h.hfr").write_bytes(FILE_MAGIC + b"\xa5\x5a\x01")
    with pytest.raises(RecordError, match="nothing recovered"):
        read_record(tmp_path / "h.hfr")


CHILD = textwrap.dedent(
    """
    import sys, time
    from heliflight.recorder import RecordWriter
    w = RecordWriter(sys.argv[1], ["t_s", "x"], {"source": "sim"}, flush_interval_s=0.02)
    k, reported = 0, -1
    while True:
        w.write_cycle([k * 0.001, float(k)])
        k += 1
        if w.cycles_flushed != reported:
            reported = w.cycles_flushed
            print(reported, flush=True)
        time.sleep(0.0002)
    """
)


def test_kill_9_loses_at_most_one_flush_interval(tmp_path: Path) -> None:
    path = tmp_path / "killed.hfr"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True, env=env)
    flushed = 0
    flushes = 0
    for line in proc.stdout:
        flushed = int(line)
        flushes += 1
        if flushes >= 8 and flushed > 0:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    rec = read_record(path)
    assert not rec.complete and rec.problem
    assert len(rec.data) >= flushed > 0
    k = np.arange(len(rec.data))
    np.testing.assert_array_equal(rec.column("x"), k)
    np.testing.assert_allclose(rec.column("t_s"), k * 0.001)
