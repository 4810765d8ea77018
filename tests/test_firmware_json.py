"""The real ArduCopter-heli firmware flying our X-Cell 60 plant through its JSON physics interface:
the generated parameter file, `heliflight physics` in lockstep, the firmware's own arming, run-up,
take-off, hover and landing on our ground model, and the backend's refusals and clean end."""
import re
import subprocess
import sys
import time

from firmware import heliflight, requires_firmware, spawn_heliflight, start_firmware, wait_for_text

pytestmark = requires_firmware

AIRFRAME = "xcell60_wang2019"
# SITL only: the JSON interface carries no rotor speed, so the RPM sensor of copter-heli.parm
# (RPM1_TYPE 10, the built-in model's) would read 0 rpm and the bridge would wait for a run-up forever
JSON_SITL_OVERLAY = "RPM1_TYPE 0\n"
SPEEDUP = ("--speedup", "4")


def _parm(tmp_path, profile: str = AIRFRAME):
    out = tmp_path / f"{tmp_path.name}.parm"
    r = heliflight("setup", "--profile", profile, "--write-parm", str(out), timeout_s=60)
    assert r.returncode == 0, r.stderr
    return out


def _physics(fw, profile: str, log_path, *extra: str) -> subprocess.Popen:
    return spawn_heliflight("physics", "--airframe", profile, "--ardupilot-json", f"127.0.0.1:{9002 + 10 * fw.instance}",
                            "--check-params", f"tcp:127.0.0.1:{fw.port + 3}", *extra, log_path=log_path)


def test_firmware_flies_the_xcell_on_our_physics_and_the_backend_ends_with_it(tmp_path):
    fw = start_firmware(tmp_path, JSON_SITL_OVERLAY, parm_files=(_parm(tmp_path),), model="json:127.0.0.1", args=SPEEDUP)
    plog = tmp_path / "physics.log"
    phys = _physics(fw, AIRFRAME, plog)
    try:
        wait_for_text(plog, "mixing parameters match", 60, phys)
        r = heliflight("setup", "--connect", fw.conn(), "--profile", AIRFRAME, "--output", "position", "--apply", "--yes",
                       timeout_s=180)
        assert r.returncode == 0, r.stdout + r.stderr
        rec = tmp_path / "hover.hfr"
        r = heliflight("fly", "--profile", AIRFRAME, "--connect", fw.conn(), "--mission", "hover", "--duration", "20",
                       "--output", "position", "--arm", "--takeoff-alt", "5", "--virtual-rc", "--record", str(rec),
                       timeout_s=400)
        out = r.stdout + r.stderr
        assert r.returncode == 0, out[-4000:] + "\n" + fw.tail()
        assert "outcome: complete; fallback LAND confirmed" in out and "vehicle disarmed" in out
        assert "rotor run-up complete" in out and "take-off done" in out
        a = heliflight("analyze", str(rec), "--json", str(tmp_path / "m.json"), timeout_s=120)
        rms = {ax: float(re.search(rf"RMS error {ax} \[m\]\s*\|\s*([0-9.]+)", a.stdout).group(1)) for ax in "xyz"}
        # ArduPilot's own GUIDED position controller on the starting-gain rule's rate loop: a hover,
        # not a tracking benchmark (measured 0.14-0.17 / 0.05-0.08 / 0.01 m)
        assert rms["z"] < 0.1 and (rms["x"] ** 2 + rms["y"] ** 2) ** 0.5 < 0.5, rms
        t_kill = time.monotonic()
        fw.kill()
        assert phys.wait(30) == 0
        assert time.monotonic() - t_kill < 25
        text = plog.read_text()
        assert "the firmware stopped sending servo frames for 5 s" in text and "Traceback" not in text
    finally:
        if phys.poll() is None:
            phys.kill()
        fw.stop()


def test_backend_refuses_a_profile_the_firmware_does_not_mix_before_it_arms(tmp_path):
    """A reversed servo in the profile but not in the firmware: one line, exit 2, while the firmware
    still waits for its position estimate (it cannot arm without the physics)."""
    src = (tmp_path / "src")
    src.mkdir()
    text = (subprocess.run([sys.executable, "-c", "from heliflight.profile import load_profile as l; "
                            f"print(l('{AIRFRAME}').source_path)"], capture_output=True, text=True).stdout.strip())
    yaml = open(text).read().replace("reversed: {swash1: false", "reversed: {swash1: true")
    assert "swash1: true" in yaml
    prof = src / "xcell_reversed.yaml"
    prof.write_text(yaml.replace(f"name: {AIRFRAME}", "name: xcell_reversed"))
    fw = start_firmware(tmp_path, JSON_SITL_OVERLAY, parm_files=(_parm(tmp_path),), model="json:127.0.0.1", args=SPEEDUP)
    plog = tmp_path / "physics.log"
    phys = _physics(fw, str(prof), plog)
    try:
        assert phys.wait(90) == 2
        err = [ln for ln in plog.read_text().splitlines() if "error:" in ln]
        assert len(err) == 1 and "SERVO1_REVERSED is 0, the profile needs 1" in err[0], plog.read_text()
        assert "Traceback" not in plog.read_text()
        assert "Arming motors" not in fw.tail(400)
    finally:
        if phys.poll() is None:
            phys.kill()
        fw.stop()
