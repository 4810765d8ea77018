"""`heliflight sim` end to end: table, JSON keys of the issue, plot file, console entry point."""
import json
import subprocess
import sys
from pathlib import Path

from heliflight.cli import main

ROOT = Path(__file__).resolve().parent.parent
KEYS = {
    "controller", "scenario", "duration_s", "diverged", "rms_error_m", "max_error_m", "rms_error_after_30s_m",
    "rms_error_yaw_rad", "rms_error_yaw_after_30s_rad", "max_abs_roll_rad", "max_abs_pitch_rad",
    "max_abs_input_rad", "rms_disturbance_estimation_error", "wall_time_s",
}


def test_sim_json_and_plot(tmp_path, capsys):
    js, png = tmp_path / "m.json", tmp_path / "f.png"
    rc = main(["sim", "--airframe", "xcell60_wang2019", "--controller", "bbs-gpio", "--scenario", "wang2019",
               "--seed", "0", "--duration", "40", "--control-dt", "0.02", "--json", str(js), "--plot", str(png)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "rms err x [m] 30s-end" in out and "bbs-gpio" in out
    m = json.loads(js.read_text())
    assert KEYS <= set(m)
    assert m["controller"] == "bbs-gpio" and m["scenario"] == "wang2019" and m["diverged"] is False
    assert m["duration_s"] == 40.0
    assert set(m["rms_error_m"]) == {"x", "y", "z"}
    assert set(m["max_abs_input_rad"]) == {"col", "lon", "lat", "ped"}
    assert set(m["rms_disturbance_estimation_error"]) == {f"d{i}" for i in range(1, 7)}
    assert m["rms_error_after_30s_m"]["z"] < 0.002
    assert png.stat().st_size > 50_000  # a real figure, not an empty canvas


def test_sim_two_controllers_writes_a_list(tmp_path):
    js = tmp_path / "m.json"
    assert main(["sim", "--controller", "bbs-gpio", "--controller", "bbs-do", "--duration", "5", "--json", str(js)]) == 0
    rows = json.loads(js.read_text())
    assert [r["controller"] for r in rows] == ["bbs-gpio", "bbs-do"]


def test_sim_bad_arguments_are_one_line_errors(capsys):
    assert main(["sim", "--controller", "nope", "--duration", "1"]) == 2
    assert main(["sim", "--scenario", "nope"]) == 2
    assert main(["sim", "--control-dt", "0"]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'nope'" in err and "unknown scenario 'nope'" in err and "Traceback" not in err


def test_console_entry_point_runs():
    out = subprocess.run([sys.executable, "-m", "heliflight", "sim", "--duration", "2", "--controller", "bbs-do"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "bbs-do" in out.stdout
