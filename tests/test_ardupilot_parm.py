"""The profile as ArduPilot TradHeli parameters (heliflight/bridge/ardupilot_parm.py): the file
``heliflight setup --write-parm`` writes, its swash rule against heliflight.mixing, and the linkage
checks and notes of ``heliflight setup``."""
from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

from heliflight.bridge import ardupilot_parm
from heliflight.bridge.ardupilot_parm import parameters, parm_text
from heliflight.bridge.setup import (SERVO_FUNCTIONS, SWASH_TYPES, linkage_notes, required_params, requirements,
                                     setup_problems)
from heliflight.cli import main
from heliflight.mixing import SERVOS, ActuatorMap
from heliflight.profile import load_profile

ROOT = Path(__file__).resolve().parent.parent
PROFILES = sorted(p for p in (ROOT / "hardware_profiles").glob("*.yaml") if load_profile(p).actuators is not None)
XCELL = ROOT / "hardware_profiles" / "xcell60_wang2019.yaml"
LINE = re.compile(r"^([A-Z][A-Z0-9_]*) (-?[0-9.]+(?:e-?[0-9]+)?)  # (.+)$")
# the firmware's own helicopter as far as these checks go (copter-heli.parm, firmware defaults), set up
READY = {"FRAME_CLASS": 6, "GUID_TIMEOUT": 0.5, "FS_GCS_ENABLE": 5, "GUID_OPTIONS": 8, "RC8_OPTION": 32,
         "SYSID_MYGCS": 254,
         **{f"SERVO{ch}_{key}": v for ch in (1, 2, 3, 4) for key, v in (("REVERSED", 0), ("TRIM", 1500))}}


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def parse(text: str) -> dict[str, tuple[float, str]]:
    """NAME -> (value, rule); every non-comment line must be ``NAME VALUE  # rule``."""
    out = {}
    for ln in text.splitlines():
        if ln.startswith("#"):
            continue
        m = LINE.match(ln)
        assert m, ln
        assert m.group(1) not in out, f"{m.group(1)} twice"
        out[m.group(1)] = (float(m.group(2)), m.group(3))
    return out


def test_setup_uses_the_one_definition_of_the_swash_and_servo_numbers():
    assert SWASH_TYPES is ardupilot_parm.SWASH_TYPES and SERVO_FUNCTIONS is ardupilot_parm.SERVO_FUNCTIONS


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.stem)
def test_written_file_of_each_shipped_profile(tmp_path, path):
    profile = load_profile(path)
    out = tmp_path / "p.parm"
    rc, text, err = run_cli("setup", "--profile", str(path), "--write-parm", str(out))
    assert rc == 0 and text == f"wrote {len(parameters(profile))} parameters to {out}\n", (text, err)
    params = parse(out.read_text())
    assert out.read_text() == parm_text(profile) and len(params) == len(parameters(profile))
    a = profile.actuators
    value = {k: v for k, (v, _) in params.items()}
    assert value["FRAME_CLASS"] == 6 and value["H_SW_TYPE"] == {"H1": 1, "H3-140": 2, "H3-120": 3}[a.swashplate]
    for servo, fn in zip(SERVOS, (33, 34, 35, 36)):
        assert value[f"SERVO{a.channels[servo]}_FUNCTION"] == fn
        assert value[f"SERVO{a.channels[servo]}_REVERSED"] == int(a.reversed[servo])
        assert value[f"SERVO{a.channels[servo]}_TRIM"] == a.servo_pwm_us.trim
    assert (value["H_COL_MIN"], value["H_COL_MAX"], value["H_CYC_MAX"]) == (1000, 2000, 4500)
    assert (value["H_COL_ANG_MIN"], value["H_COL_ANG_MAX"]) == (a.collective_deg.min, a.collective_deg.max)
    assert params["SERVO1_TRIM"][1] == "actuators.servo_pwm_us.trim"


def firmware_swash_pwm(params: dict[str, float], roll: float, pitch: float, c: float, channels) -> list[float]:
    """AP_MotorsHeli_Single::move_actuators + AP_MotorsHeli_Swash (H3-120), unreversed servos."""
    r, p = (0.866025, -0.866025, 0.0), (0.5, 0.5, -1.0)
    c_s = (params["H_COL_MIN"] - 1000 + c * (params["H_COL_MAX"] - params["H_COL_MIN"])) / 1000
    return [params[f"SERVO{ch}_TRIM"] + 500 * (2 * (0.45 * (r[i] * roll + p[i] * pitch) + c_s) - 1)
            for i, ch in enumerate(channels)]


def test_the_swash_rule_holds_numerically_against_mixing():
    profile = load_profile(XCELL)
    amap = ActuatorMap.from_profile(profile)
    assert amap.swashplate == "H3-120" and not any(amap.reversed)
    params = {v.name: float(v.value) for v in parameters(profile)}
    for u in ([0, 0, 0, 0], [0.05, 0.03, -0.04, 0.1], [-0.06, -0.04, 0.05, -0.2], [0.04, 0.06, 0.05, 0],
              [-0.08, -0.03, 0.03, 0.1]):
        roll, pitch, c, _ = amap.u_to_controls(u)[[0, 1, 3, 2]]
        assert abs(roll) <= 1 and abs(pitch) <= 1 and 0 < c < 1
        mix = amap.mix(np.array(u, dtype=float))
        assert not any(mix.saturated), u
        want = firmware_swash_pwm(params, roll, pitch, c, amap.channels[:3])
        got = [mix.pwm_us[ch] for ch in amap.channels[:3]]
        assert np.allclose(got, want, atol=1.0), (u, got, want)


def test_reversal_and_trim_are_checked_in_every_output():
    linkage = parameters(load_profile(XCELL))
    for output in ("rates", "position", "actuators"):
        names = required_params("ardupilot", output, linkage=linkage)
        assert {"SERVO1_REVERSED", "SERVO4_REVERSED", "SERVO1_TRIM", "SERVO4_TRIM"} <= set(names)
    assert not any(n.startswith("SERVO") for n in required_params("px4", "rates", linkage=linkage))
    assert setup_problems("ardupilot", "rates", READY, linkage=linkage) == []
    probs = setup_problems("ardupilot", "rates", dict(READY, SERVO2_REVERSED=1), linkage=linkage)
    assert len(probs) == 1 and probs[0].startswith("SERVO2_REVERSED = 1: needed 0") and "actuators.reversed.swash2" in probs[0]
    probs = setup_problems("ardupilot", "position", dict(READY, SERVO1_TRIM=1520), linkage=linkage)
    assert len(probs) == 1 and probs[0].startswith("SERVO1_TRIM = 1520: needed 1500 us")
    req = {r.name: r for r in requirements("ardupilot", "rates", linkage=linkage)}["SERVO1_TRIM"]
    assert not req.writable and np.isnan(req.verdict(1520, READY)) and req.verdict(1500, READY) is None
    # an autopilot without them (our SITL) has nothing to mix differently
    assert setup_problems("ardupilot", "rates", {k: v for k, v in READY.items() if "SERVO" not in k}, linkage=linkage) == []


def test_collective_and_cyclic_ranges_are_notes_never_problems():
    linkage = parameters(load_profile(XCELL))
    heli = dict(READY, H_COL_MIN=1460, H_COL_MAX=1740, H_CYC_MAX=2500, H_COL_ANG_MIN=-2, H_COL_ANG_MAX=12)
    assert setup_problems("ardupilot", "rates", heli, linkage=linkage) == []
    notes = linkage_notes(linkage, heli)
    assert [n.split()[1] for n in notes] == ["H_COL_MIN", "H_COL_MAX", "H_COL_ANG_MIN", "H_CYC_MAX"]
    assert notes[0] == ("note: H_COL_MIN is 1460, the profile's linkage assumes 1000 (c = 0 at the servos' full "
                        "travel (mixing.py)): blade-pitch values of the profile are in its own scale")
    same = dict(READY, H_COL_MIN=1000, H_COL_MAX=2000, H_CYC_MAX=4500, H_COL_ANG_MIN=-3, H_COL_ANG_MAX=12)
    assert linkage_notes(linkage, same) == [] and linkage_notes(linkage, READY) == []


def test_write_parm_bad_input_is_one_line_and_exit_2(tmp_path):
    rc, _, err = run_cli("setup", "--profile", str(XCELL), "--write-parm", "/nonexistent/dir/x.parm")
    assert rc == 2 and err.count("\n") == 1 and "/nonexistent/dir/x.parm" in err and "Traceback" not in err
    rc, _, err = run_cli("setup", "--profile", str(XCELL))
    assert rc == 2 and err.count("\n") == 1 and "--connect" in err and "--write-parm" in err
    bare = tmp_path / "bare.yaml"
    text = XCELL.read_text()
    start = text.index("\nactuators:")
    bare.write_text(text[:start] + text[text.index("\n\n", start):])
    assert load_profile(bare).actuators is None
    rc, _, err = run_cli("setup", "--profile", str(bare), "--write-parm", str(tmp_path / "x.parm"))
    assert rc == 2 and err.count("\n") == 1 and "'actuators' section" in err
    assert not (tmp_path / "x.parm").exists()


def test_write_parm_by_profile_name_needs_no_connect(tmp_path):
    out = tmp_path / "tmp" / "x.parm"
    out.parent.mkdir()
    rc, text, _ = run_cli("setup", "--profile", "xcell60_wang2019", "--write-parm", str(out))
    assert rc == 0 and out.exists() and text.count("\n") == 1 and text.startswith("wrote ")
