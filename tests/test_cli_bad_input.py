"""Bad input on the command line: one line naming the input and what is allowed, exit 2, no traceback."""
import subprocess
import sys
from pathlib import Path

import pytest

from heliflight.cli import main

ROOT = Path(__file__).resolve().parent.parent
PROFILE = ROOT / "hardware_profiles" / "xcell60_wang2019.yaml"
NO_SERVER = "tcp:127.0.0.1:9"  # nothing listens: reaching the link would be a different error


def run_cli(capsys, *argv: str) -> str:
    assert main(list(argv)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


@pytest.fixture
def files(tmp_path):
    bad_utf8 = tmp_path / "latin1.yaml"
    bad_utf8.write_bytes(b"name: h\xe9li\nmodel: wang2019\n")
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 5000 + "]" * 5000)
    deep_block = tmp_path / "deep_block.yaml"
    deep_block.write_text("".join("  " * i + "a:\n" for i in range(5000)) + "  " * 5000 + "1\n")
    malformed = tmp_path / "mission.yaml"
    malformed.write_text("waypoints:\n  - {north_m: 1, east_m: [\n  - : :\n")
    dup = tmp_path / "dup.yaml"
    dup.write_text(PROFILE.read_text().replace("tail: 4}", "tail: 1}"))
    return {"utf8": bad_utf8, "deep": deep, "deep_block": deep_block, "malformed": malformed, "dup": dup}


@pytest.mark.parametrize("key", ["utf8", "deep", "deep_block"])
def test_bad_profile_file(capsys, files, key):
    err = run_cli(capsys, "fly", "--profile", str(files[key]), "--connect", NO_SERVER)
    assert str(files[key]) in err and "profile" in err
    err = run_cli(capsys, "sitl", "--airframe", str(files[key]), "--listen", "tcp:127.0.0.1:0")
    assert str(files[key]) in err


@pytest.mark.parametrize("key", ["utf8", "deep", "malformed"])
def test_bad_mission_file(capsys, files, key):
    err = run_cli(capsys, "fly", "--profile", str(PROFILE), "--connect", NO_SERVER, "--mission", str(files[key]))
    assert str(files[key]) in err


def test_duplicate_servo_channels(capsys, files):
    err = run_cli(capsys, "fly", "--profile", str(files["dup"]), "--connect", NO_SERVER, "--mission", "hover")
    assert "actuators.channels" in err
    err = run_cli(capsys, "sitl", "--airframe", str(files["dup"]), "--listen", "tcp:127.0.0.1:0")
    assert "actuators.channels" in err


@pytest.mark.parametrize("argv, says", [
    (["--home", "999", "0", "0"], "--home: latitude"),
    (["--home", "47", "200", "0"], "--home: longitude"),
    (["--home", "47", "8", "nan"], "--home: altitude"),
    (["--wind", "nan", "0"], "--wind"),
    (["--wind", "0", "inf"], "--wind"),
    (["--gusts", "-1"], "--gusts"),
    (["--lockstep-dt", "0"], "--lockstep-dt"),
    (["--speedup", "nan"], "--speedup"),
    (["--pacing", "spin", "--lockstep"], "--pacing spin"),
    (["--listen", "tcp:127.0.0.1:99999"], "port 99999"),
])
def test_sitl_numbers(capsys, argv, says):
    err = run_cli(capsys, "sitl", "--listen", "tcp:127.0.0.1:0", *argv)
    assert says in err


@pytest.mark.parametrize("argv, says", [
    (["--connect", "tcp:127.0.0.1:99999"], "--connect: port"),
    (["--connect", "tcp:127.0.0.1:http"], "--connect: port"),
    (["--connect", "bogus"], "--connect"),
    (["--connect", "/dev/ttyAMA0,fast"], "DEVICE,BAUD with BAUD a positive number"),
    (["--telemetry-timeout-ms", "0"], "--telemetry-timeout-ms"),
    (["--telemetry-timeout-ms", "nan"], "--telemetry-timeout-ms"),
    (["--duration", "-5"], "--duration"),
    (["--slew-full-travel-s", "0"], "--slew-full-travel-s"),
    (["--rate", "nan"], "--rate"),
    (["--takeoff-alt", "nan"], "--takeoff-alt"),
    (["--realtime-priority", "0"], "--realtime-priority must be in [1, 99]"),
    (["--loop-poll-us", "20000"], "--loop-poll-us must be in [0, one period"),
    (["--loop-poll-us", "nan"], "--loop-poll-us must be in"),
    (["--realtime-priority", "100"], "--realtime-priority must be in [1, 99]"),
])
def test_fly_flags(capsys, argv, says):
    args = ["fly", "--profile", str(PROFILE), "--mission", "hover", "--connect", NO_SERVER]
    err = run_cli(capsys, *args, *argv)
    assert says in err


def test_one_line_from_a_real_process(files):
    """The installed entry point, not just main(): stderr is one line and the exit code 2."""
    res = subprocess.run([sys.executable, "-m", "heliflight", "fly", "--profile", str(files["utf8"]),
                          "--connect", "tcp:127.0.0.1:99999"], capture_output=True, text=True, timeout=60,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
