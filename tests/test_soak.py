"""tools/soak.py's judgement on a real record file: per-minute rows from the record and the samples,
flat when nothing grows, "NOT flat" naming what grew (the long flights themselves: docs/bridge.md)."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

from heliflight.record_fields import CYCLE_FIELDS
from heliflight.recorder import RecordWriter, read_record

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("soak", ROOT / "tools" / "soak.py")
soak = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(soak)


def _record(path: Path, minutes: int, rate_hz: float, d_growth: float = 0.0):
    idx = {n: i for i, n in enumerate(CYCLE_FIELDS)}
    with RecordWriter(path, CYCLE_FIELDS, {"mission": "hover"}) as w:
        for k in range(int(minutes * 60 * rate_hz)):
            t = k / rate_hz
            row = [math.nan] * len(CYCLE_FIELDS)
            row[idx["t_s"]] = t
            row[idx["loop.period_s"]] = 1.0 / rate_hz + (0.002 if k % 50 == 0 else 0.0)
            row[idx["loop.overrun"]] = 1.0 if k % 600 == 0 else 0.0
            row[idx["loop.latency_s"]] = 4e-4
            for i in range(1, 7):
                row[idx[f"obs.d_hat.d{i}"]] = (0.5 + d_growth * t) * math.sin(t + i)
            w.write_cycle(row)
    return read_record(path)


def _samples(minutes: int, rss_growth_mb: float, cpu_per_cycle_us: float, rate_hz: float):
    return [{"t_s": 60.0 * k, "rss_mb": 200.0 + rss_growth_mb * k, "cpu_s": cpu_per_cycle_us * 1e-6 * rate_hz * 60.0 * k,
             "record_bytes": 1_000_000 * k} for k in range(minutes + 1)]


def test_flat_flight_is_judged_flat_with_per_minute_rows(tmp_path):
    rec = _record(tmp_path / "r.hfr", 6, 20.0)
    rows = soak.minutes_table(_samples(6, 0.1, 500.0, 20.0), rec)
    assert [r["cycles"] for r in rows] == [1200] * 6
    assert all(r["overruns"] == 2 for r in rows) and rows[0]["cpu_per_cycle_us"] == pytest.approx(500.0)
    assert rows[2]["period_p99_ms"] == pytest.approx(52.0, abs=0.5) and rows[2]["latency_p99_ms"] == pytest.approx(0.4)
    v = soak.verdict(rows)
    assert all(ok for ok, _ in v.values()), v


def test_growth_is_named(tmp_path):
    rec = _record(tmp_path / "r.hfr", 6, 20.0, d_growth=0.02)
    rows = soak.minutes_table(_samples(6, 3.0, 500.0, 20.0), rec)
    v = soak.verdict(rows)
    assert not v["rss"][0] and "+12.0" in v["rss"][1]  # 3 MB a minute: a leak
    assert not v["observers"][0]  # an observer state that drifts
    assert v["record"][0] and v["cpu_per_cycle_us"][0]
    assert not soak.verdict(rows[:3])["duration"][0]  # too short to judge
