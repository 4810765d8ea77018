"""The README's main-job command works on a fresh checkout (no hardware)."""
import json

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
