"""Identification and both outputs on the real ArduCopter-heli 4.5.7 firmware (skips without
HELIFLIGHT_ARDUPILOT_SITL; see tests/firmware.py). Two cold boots, flown at the same time (each
scenario mostly waits on real time: EKF, run-up, flights):

Rates output: ``heliflight setup --output rates --apply`` (GUID_OPTIONS 8: rates-output thrust is
the collective; GUID_TIMEOUT, FS_GCS_ENABLE), one flight of ``--mission identify:roll,pitch`` (the
rateloop law holds the hover), then ``heliflight identify`` on its record; on the same boot the
profile's default law (the rateloop wrapper) holds a 30 s hover within 0.025 m 3-D RMS and flies
the first 30 s of the figure eight (the climb and the 7 s lateral velocity step, its worst part)
within 0.12 m, no failsafe (measured: 30 s hover 0.019 m, figure eight 0.088 m).

Servo level: ``heliflight setup --profile ardupilot_sitl_heli_act --output actuators --apply``
(uploads heliflight_act.lua, reboots), then the profile's default law (rateloop at servo level around
bbs-do: the rate it asks for is sent as the servo by the identified gain) holds a 30 s hover within
0.025 m and flies the first 30 s of the figure eight within 0.10 m, no failsafe, through the Lua
path (measured: 60 s hover 0.013 m, 80 s figure eight 0.052 m); then ``heliflight identify`` on the
boot's own DataFlash log (RCOU = the servos the bridge sent) finds the heli model's roll servo ->
rate gain (SIM_Helicopter.cpp: Lflt / tf = 25.7 rad/s per rad through our mixing) and its 50 ms
servo buffer. The 60 / 80 s flights are in docs/identify.md. Bounded: <= 9 min for both.
"""
from __future__ import annotations

import json
import re
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from firmware import heliflight, requires_firmware, start_firmware

pytestmark = requires_firmware
PROFILE = Path(__file__).resolve().parent.parent / "hardware_profiles" / "ardupilot_sitl_heli.yaml"
SERVO_PROFILE = PROFILE.with_name("ardupilot_sitl_heli_act.yaml")


@pytest.fixture(scope="module", autouse=True)
def servo_level_flights(tmp_path_factory):
    """The servo-level scenario on its own firmware, in the background from the module's start."""
    t0 = time.monotonic()
    fw = start_firmware(tmp_path_factory.mktemp("servo"))
    with ThreadPoolExecutor(1) as pool:
        fut = pool.submit(_servo_level_scenario, fw)
        yield fut, t0
        fut.cancel()


def _servo_level_scenario(fw) -> dict:
    out: dict = {"flights": {}}
    try:
        setup = heliflight("setup", "--connect", fw.conn(), "--profile", str(SERVO_PROFILE), "--output", "actuators",
                           "--apply", timeout_s=180)
        out["setup"] = (setup.returncode, setup.stdout + setup.stderr)
        if setup.returncode != 0:
            return out
        for mission in ("hover", "figure8"):
            rec = fw.rundir / f"{mission}.hfr"
            res = heliflight("fly", "--profile", str(SERVO_PROFILE), "--connect", fw.conn(), "--mission", mission,
                             "--duration", "30", "--output", "actuators", "--arm", "--takeoff-alt", "5",
                             "--virtual-rc", "--telemetry-timeout-ms", "250", "--record", str(rec), timeout_s=200)
            out["flights"][mission] = (res.stdout + res.stderr, _rms_3d_m(rec) if rec.exists() else None)
    finally:
        fw.stop()
    logs = sorted((fw.rundir / "logs").glob("*.BIN"))
    if logs:
        new = fw.rundir / "re.yaml"
        ident = heliflight("identify", str(logs[-1]), "--base", str(SERVO_PROFILE), "--output", "actuators",
                           "--axes", "roll", "--out", str(new), timeout_s=120)
        out["identify"] = (ident.returncode, ident.stdout + ident.stderr,
                           json.loads(new.with_suffix(".provenance.json").read_text()) if ident.returncode == 0 else None)
    return out


def test_identify_mission_on_the_firmware_then_identify_its_record(tmp_path):
    t0 = time.monotonic()
    fw = start_firmware(tmp_path)
    try:
        setup = heliflight("setup", "--connect", fw.conn(), "--profile", str(PROFILE), "--output", "rates", "--apply",
                           timeout_s=120)
        assert setup.returncode == 0, setup.stdout + setup.stderr
        rec = tmp_path / "id.hfr"
        res = heliflight("fly", "--profile", str(PROFILE), "--connect", fw.conn(), "--mission", "identify:roll,pitch",
                         "--output", "rates", "--controller", "rateloop", "--arm", "--takeoff-alt", "5",
                         "--virtual-rc", "--record", str(rec), timeout_s=200)
        out = res.stdout + res.stderr
        assert rec.exists(), out[-3000:]
        assert "GUIDED confirmed" in out, out[-3000:]
        assert "mission complete" in out, out[-3000:]  # no failsafe through the excitation
        logs, new = [str(rec)], tmp_path / "id.yaml"
        ident = _identify(logs, new, tmp_path)
        advice = re.search(r"fly `--mission (identify:[a-z,]+)` again", ident.stderr)
        again = advice.group(1) if ident.returncode != 0 and advice else None
        if ident.returncode == 0 and max(_validation_vaf(new), default=0.0) < VALIDATION_VAF_PCT:
            again = "identify:roll,pitch"  # a model that predicts its held-out manoeuvre poorly: more data
        if again:  # as an owner would: fly again and identify from both logs
            logs.append(str(tmp_path / "id2.hfr"))
            res = heliflight("fly", "--profile", str(PROFILE), "--connect", fw.conn(), "--mission", again,
                             "--output", "rates", "--controller", "rateloop", "--arm", "--takeoff-alt", "5",
                             "--virtual-rc", "--record", logs[-1], timeout_s=200)
            assert "mission complete" in res.stdout + res.stderr, (res.stdout + res.stderr)[-3000:]
            ident = _identify(logs, new, tmp_path)
        for mission, duration, limit_m in (("hover", "30", 0.025), ("figure8", "30", 0.12)):
            rec_m = tmp_path / f"{mission}.hfr"
            res = heliflight("fly", "--profile", str(PROFILE), "--connect", fw.conn(), "--mission", mission,
                             "--duration", duration, "--output", "rates", "--arm", "--takeoff-alt", "5",
                             "--virtual-rc", "--record", str(rec_m), timeout_s=200)
            out = res.stdout + res.stderr
            assert "flying " + mission + " (rateloop)" in out, out[-3000:]
            assert "mission complete" in out, out[-3000:]
            assert _rms_3d_m(rec_m) <= limit_m, (mission, _rms_3d_m(rec_m))
    finally:
        fw.stop()
    assert ident.returncode == 0, ident.stderr
    side = json.loads(new.with_suffix(".provenance.json").read_text())
    fitted = [v for v in side["values"] if v["key"].startswith("controllers.rateloop.delay_s")
              and v.get("status") == "identified"]
    assert fitted, ident.stdout
    assert len(fitted) == 2 and all(0.0 <= v["value"] <= 0.3 for v in fitted)
    # the fitted model predicts the manoeuvre it was not fitted on (measured: pitch 97.5 %, roll 74-77 %)
    val = _validation_vaf(new)
    assert val and max(val) >= VALIDATION_VAF_PCT, ident.stdout
    assert time.monotonic() - t0 < 540


def test_servo_level_hover_and_figure_eight_then_identify_the_firmware_log(servo_level_flights):
    fut, t0 = servo_level_flights
    out = fut.result(timeout=max(1.0, 540 - (time.monotonic() - t0)))
    rc, text = out["setup"]
    assert rc == 0, text
    for mission, limit_m in (("hover", 0.025), ("figure8", 0.10)):
        text, rms = out["flights"][mission]
        assert "actuator path live" in text, text[-3000:]
        assert f"flying {mission} (rateloop)" in text, text[-3000:]
        assert "mission complete" in text, text[-3000:]
        assert rms is not None and rms <= limit_m, (mission, rms)
    assert "identify" in out, "the firmware wrote no DataFlash log"
    rc, text, side = out["identify"]
    assert rc == 0, text
    vals = {v["key"]: v for v in side["values"]}
    s2r = vals["physics.b_matrix_1_s2[0][2]"]["servo_to_rate"]
    assert s2r["gain_rad_s_per_rad"] == pytest.approx(25.7, rel=0.2), text  # measured 27.9
    assert 0.03 <= s2r["delay_s"] <= 0.08, text  # measured 51 ms: the 50 ms buffer
    assert time.monotonic() - t0 < 540


VALIDATION_VAF_PCT = 80.0


def _validation_vaf(profile: Path) -> list[float]:
    """The rate-loop fits' validation VAF (%) from identify's provenance beside ``profile``."""
    side = json.loads(profile.with_suffix(".provenance.json").read_text())
    return [v["validation_vaf_pct"] for v in side["values"] if v["key"].startswith("controllers.rateloop.")
            and v.get("validation_vaf_pct") is not None]


def _identify(logs: list[str], out: Path, tmp_path: Path):
    return heliflight("identify", *logs, "--base", str(PROFILE), "--out", str(out), "--axes", "roll,pitch",
                      "--report", str(tmp_path / "rep"), timeout_s=120)


def _rms_3d_m(path: Path) -> float:
    from heliflight.recorder import read_record

    r = read_record(path)
    e = np.stack([r.column(f"est.pos_ned_m.{a}") - r.column(f"ref.pos_ned_m.{a}") for a in "xyz"], axis=1)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
