"""Identification on the real ArduCopter-heli 4.5.7 firmware (skips without HELIFLIGHT_ARDUPILOT_SITL).

One cold boot, ``heliflight setup --output rates --apply`` (GUID_OPTIONS 8: rates-output thrust is the
collective; GUID_TIMEOUT, FS_GCS_ENABLE), one flight of ``--mission identify:roll,pitch`` in rates output (the rateloop law holds the hover), then ``heliflight identify`` on its
record; then, on the same boot (the EKF is up), the profile's default law (no --controller: the
rateloop wrapper) holds a 30 s hover within 0.025 m 3-D RMS and flies the first 30 s of the
figure eight (the climb and the 7 s lateral velocity step, its worst part) within 0.12 m, no
failsafe (measured: 30 s hover 0.019 m, figure eight 0.088 m; the 60 / 80 s flights are in
docs/identify.md). Bounded:
<= 9 min.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from firmware import heliflight, requires_firmware, start_firmware

pytestmark = requires_firmware
PROFILE = Path(__file__).resolve().parent.parent / "hardware_profiles" / "ardupilot_sitl_heli.yaml"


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
    new = tmp_path / "id.yaml"
    ident = heliflight("identify", str(rec), "--base", str(PROFILE), "--out", str(new), "--axes", "roll,pitch",
                       "--report", str(tmp_path / "rep"), timeout_s=120)
    assert ident.returncode == 0, ident.stderr
    side = json.loads(new.with_suffix(".provenance.json").read_text())
    fitted = [v for v in side["values"] if v["key"].startswith("controllers.rateloop.delay_s")
              and v.get("status") == "identified"]
    assert fitted, ident.stdout
    assert len(fitted) == 2 and all(0.0 <= v["value"] <= 0.3 for v in fitted)
    # the fitted model predicts the manoeuvre it was not fitted on (measured: pitch 97.5 %, roll 74-77 %)
    val = [v.get("validation_vaf_pct") for v in side["values"] if v["key"].startswith("controllers.rateloop.")
           and v.get("validation_vaf_pct") is not None]
    assert val and max(val) >= 80.0, ident.stdout
    assert time.monotonic() - t0 < 540


def _rms_3d_m(path: Path) -> float:
    from heliflight.recorder import read_record

    r = read_record(path)
    e = np.stack([r.column(f"est.pos_ned_m.{a}") - r.column(f"ref.pos_ned_m.{a}") for a in "xyz"], axis=1)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
