"""Servo-level output on the real ArduCopter-heli 4.5.7 firmware with the identified profile
(skips without HELIFLIGHT_ARDUPILOT_SITL; see tests/firmware.py).

One cold boot, ``heliflight setup --profile ardupilot_sitl_heli_act --output actuators --apply``
(uploads heliflight_act.lua, reboots), then on that boot the profile's default law (rateloop at
servo level around bbs-do: the rate it asks for is sent as the servo by the identified gain) holds
a 30 s hover within 0.025 m 3-D RMS and flies the first 30 s of the figure eight within 0.10 m,
no failsafe, through the Lua path (measured: 60 s hover 0.013 m, 80 s figure eight 0.052 m;
docs/identify.md). Then ``heliflight identify`` on the boot's own DataFlash log (RCOU = the
servos the bridge sent) finds the heli model's roll servo -> rate gain (SIM_Helicopter.cpp:
Lflt / tf = 25.7 rad/s per rad through our mixing) and its 50 ms servo buffer. Bounded: <= 8 min.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from firmware import heliflight, requires_firmware, start_firmware

pytestmark = requires_firmware
PROFILE = Path(__file__).resolve().parent.parent / "hardware_profiles" / "ardupilot_sitl_heli_act.yaml"


def test_servo_level_hover_and_figure_eight_then_identify_the_firmware_log(tmp_path):
    t0 = time.monotonic()
    fw = start_firmware(tmp_path)
    try:
        setup = heliflight("setup", "--connect", fw.conn(), "--profile", str(PROFILE), "--output", "actuators",
                           "--apply", timeout_s=180)
        assert setup.returncode == 0, setup.stdout + setup.stderr
        for mission, limit_m in (("hover", 0.025), ("figure8", 0.10)):
            rec = tmp_path / f"{mission}.hfr"
            res = heliflight("fly", "--profile", str(PROFILE), "--connect", fw.conn(), "--mission", mission,
                             "--duration", "30", "--output", "actuators", "--arm", "--takeoff-alt", "5",
                             "--virtual-rc", "--telemetry-timeout-ms", "250", "--record", str(rec), timeout_s=200)
            out = res.stdout + res.stderr
            assert "actuator path live" in out, out[-3000:]
            assert f"flying {mission} (rateloop)" in out, out[-3000:]
            assert "mission complete" in out, out[-3000:]
            assert _rms_3d_m(rec) <= limit_m, (mission, _rms_3d_m(rec))
    finally:
        fw.stop()
    logs = sorted((fw.rundir / "logs").glob("*.BIN"))
    assert logs, "the firmware wrote no DataFlash log"
    new = tmp_path / "re.yaml"
    ident = heliflight("identify", str(logs[-1]), "--base", str(PROFILE), "--output", "actuators", "--axes", "roll",
                       "--out", str(new), timeout_s=120)
    assert ident.returncode == 0, ident.stdout + ident.stderr
    side = {v["key"]: v for v in json.loads(new.with_suffix(".provenance.json").read_text())["values"]}
    s2r = side["physics.b_matrix_1_s2[0][2]"]["servo_to_rate"]
    assert s2r["gain_rad_s_per_rad"] == pytest.approx(25.7, rel=0.2), ident.stdout  # measured 27.9
    assert 0.03 <= s2r["delay_s"] <= 0.08, ident.stdout  # measured 51 ms: the 50 ms buffer
    assert time.monotonic() - t0 < 480


def _rms_3d_m(path: Path) -> float:
    from heliflight.recorder import read_record

    r = read_record(path)
    e = np.stack([r.column(f"est.pos_ned_m.{a}") - r.column(f"ref.pos_ned_m.{a}") for a in "xyz"], axis=1)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
