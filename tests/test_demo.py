"""The README's main-job command works on a fresh checkout (no hardware)."""
import json
import os
import subprocess
import sys
from pathlib import Path

from heliflight.cli import main


def test_demo_runs_and_reports(tmp_path, capsys):
    assert main(["demo", "--offline", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "bbs-gpio" in out and "bbs-do" in out
    rows = json.loads((tmp_path / "metrics.json").read_text())
    g, d = rows
    assert not g["diverged"] and not d["diverged"]
    assert g["rms_error_after_30s_m"]["z"] * 5 <= d["rms_error_after_30s_m"]["z"]
    assert (tmp_path / "demo.png").stat().st_size > 50_000


def test_main_job_demo_through_sitl_and_bridge(tmp_path, monkeypatch, capsys):
    """`heliflight demo` (the README's main job): SITL on loopback + bridge, JSON, record, report."""
    from test_cli_sim import KEYS

    from heliflight.recorder import read_record

    monkeypatch.chdir(tmp_path)
    js = tmp_path / "demo.json"
    assert main(["demo", "--lockstep", "--duration", "40", "--json", str(js)]) == 0
    m = json.loads(js.read_text())
    assert KEYS <= set(m)
    assert set(m["loop"]) >= {"rate_hz", "period_p50_ms", "period_p99_ms", "overruns", "latency_p99_ms"}
    assert m["failsafe"] is None and m["diverged"] is False
    assert m["loop"]["rate_hz"] == 100.0
    assert m["rms_error_after_30s_m"]["z"] < 0.005  # measured 4e-4 m (80 s run: 4.9e-4)
    assert m["max_abs_roll_rad"] < 0.6
    rec = read_record(tmp_path / "demo.hfr")
    assert rec.complete and rec.meta["source"] == "sitl"
    assert (tmp_path / "demo_report" / "report.html").stat().st_size > 100_000
    assert "failsafe" in capsys.readouterr().out


def test_main_job_in_real_time_with_a_core_kept_busy(tmp_path):
    """`heliflight demo` as the README runs it (real time, the SITL in its own process) beside a
    process that keeps one core busy: the flight completes and tracks as on a quiet machine
    (measured, 80 s, one core busy: x/y/z 28/34/16 mm after 30 s, loop p99 13.7 ms)."""
    js = tmp_path / "demo.json"

    def fly() -> subprocess.CompletedProcess:
        burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            return subprocess.run([sys.executable, "-m", "heliflight", "demo", "--duration", "40", "--json", str(js),
                                   "--report", ""], cwd=tmp_path, capture_output=True, text=True, timeout=240,
                                  env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)})
        finally:
            burner.kill()
            burner.wait()

    r = fly()
    # as in test_bridge_realtime.py: a failsafe of a run whose own loop could not keep its period
    # (p99 over two periods: the host took the other core too) says nothing about the law; repeated once
    if r.returncode != 0 and js.exists():
        m = json.loads(js.read_text())
        if m["failsafe"] and m["loop"]["period_p99_ms"] > 2.0 * 1e3 / m["loop"]["rate_hz"]:
            print(f"repeating the demo after a starved loop: {m['failsafe']}, period p99 {m['loop']['period_p99_ms']:.1f} ms")
            r = fly()
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    m = json.loads(js.read_text())
    assert m["failsafe"] is None and not m["diverged"] and m["loop"]["rate_hz"] == 100.0
    assert max(m["rms_error_after_30s_m"].values()) < 0.08
