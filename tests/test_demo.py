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
