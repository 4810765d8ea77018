"""The real ArduCopter-heli firmware flying our X-Cell 60 plant through its JSON physics interface:
the generated parameter file, `heliflight physics` in lockstep, the backend's refusal of a profile
the firmware does not mix, then the firmware's own arming, run-up, take-off, hover and landing on
our ground model, and the backend's clean end when the firmware stops. One boot (the suite's time)."""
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
SPEEDUP = ("--speedup", "5")


def _physics(fw, profile: str, log_path, *extra: str) -> subprocess.Popen:
    return spawn_heliflight("physics", "--airframe", profile, "--ardupilot-json", f"127.0.0.1:{9002 + 10 * fw.instance}",
                            "--check-params", f"tcp:127.0.0.1:{fw.port + 3}", *extra, log_path=log_path)


def _reversed_profile(tmp_path):
    """The X-Cell with its swash1 servo reversed: a helicopter the firmware's parameters do not describe."""
    text = subprocess.run([sys.executable, "-c", "from heliflight.profile import load_profile as l; "
                           f"print(l('{AIRFRAME}').source_path)"], capture_output=True, text=True).stdout.strip()
    yaml = open(text).read().replace("reversed: {swash1: false", "reversed: {swash1: true")
    assert "swash1: true" in yaml
    prof = tmp_path / "xcell_reversed.yaml"
    prof.write_text(yaml.replace(f"name: {AIRFRAME}", "name: xcell_reversed"))
    return prof


def test_firmware_flies_the_xcell_on_our_physics_after_refusing_a_wrong_profile(tmp_path):
    parm = tmp_path / "xcell.parm"
    r = heliflight("setup", "--profile", AIRFRAME, "--write-parm", str(parm), timeout_s=60)
    assert r.returncode == 0, r.stderr
    fw = start_firmware(tmp_path, JSON_SITL_OVERLAY, parm_files=(parm,), model="json:127.0.0.1", args=SPEEDUP)
    phys = None
    try:
        # 1. a physics of another helicopter: one line, exit 2, while the firmware still waits to arm
        wrong_log = tmp_path / "physics_wrong.log"
        wrong = _physics(fw, str(_reversed_profile(tmp_path)), wrong_log)
        assert wrong.wait(90) == 2
        text = wrong_log.read_text()
        err = [ln for ln in text.splitlines() if "error:" in ln]
        assert len(err) == 1 and "SERVO1_REVERSED is 0, the profile needs 1" in err[0], text
        assert "Traceback" not in text and "Arming motors" not in fw.tail(400)
        # 2. the right one: the firmware flies on it (ArduPilot's own GUIDED controller)
        plog = tmp_path / "physics.log"
        phys = _physics(fw, AIRFRAME, plog)
        wait_for_text(plog, "mixing parameters match", 60, phys)
        r = heliflight("setup", "--connect", fw.conn(), "--profile", AIRFRAME, "--output", "position", "--apply", "--yes",
                       timeout_s=180)
        assert r.returncode == 0, r.stdout + r.stderr
        rec = tmp_path / "hover.hfr"
        r = heliflight("fly", "--profile", AIRFRAME, "--connect", fw.conn(), "--mission", "hover", "--duration", "15",
                       "--output", "position", "--arm", "--takeoff-alt", "5", "--virtual-rc", "--record", str(rec),
                       timeout_s=400)
        out = r.stdout + r.stderr
        assert r.returncode == 0, out[-4000:] + "\n" + fw.tail()
        assert "outcome: complete; fallback LAND confirmed" in out and "vehicle disarmed" in out
        assert "rotor run-up complete" in out and "take-off done" in out
        a = heliflight("analyze", str(rec), timeout_s=120)
        rms = {ax: float(re.search(rf"RMS error {ax} \[m\]\s*\|\s*([0-9.]+)", a.stdout).group(1)) for ax in "xyz"}
        # ArduPilot's own GUIDED position controller on the starting-gain rule's rate loop (measured
        # 3-D 0.023 m in a 30 s hover): a hover, not a tracking benchmark
        assert rms["z"] < 0.1 and (rms["x"] ** 2 + rms["y"] ** 2) ** 0.5 < 0.2, rms
        # 3. the firmware stops: the backend ends by itself, with a message
        t_kill = time.monotonic()
        fw.kill()
        assert phys.wait(30) == 0
        assert time.monotonic() - t_kill < 25
        text = plog.read_text()
        assert "the firmware stopped sending servo frames for 5 s" in text and "Traceback" not in text
    finally:
        if phys is not None and phys.poll() is None:
            phys.kill()
        fw.stop()


PIPELINE_AIRFRAME = "trex250_ppc"


def _rms_3d(rec) -> float:
    a = heliflight("analyze", str(rec), timeout_s=120)
    rms = [float(re.search(rf"RMS error {ax} \[m\]\s*\|\s*([0-9.]+)", a.stdout).group(1)) for ax in "xyz"]
    return sum(v * v for v in rms) ** 0.5


def test_owner_pipeline_flies_the_trex_on_our_physics_with_nothing_tuned(tmp_path):
    """docs/own_helicopter.md on one cold boot of the firmware flying our T-REX 250: the generated
    parameter file, the first-flight profile predicted from the model and the firmware's own
    parameters, the identification flight with the law in rates output, `identify` on its record, and
    a hover with the identified profile. Each step's output is the next one's input, unedited."""
    from firmware import FIRMWARE_DIR

    parm, first, ident = tmp_path / "trex.parm", tmp_path / "first.yaml", tmp_path / "ident.yaml"
    r = heliflight("setup", "--profile", PIPELINE_AIRFRAME, "--write-parm", str(parm), timeout_s=60)
    assert r.returncode == 0, r.stderr
    r = heliflight("identify", "--predict", "--base", PIPELINE_AIRFRAME, "--autopilot-params",
                   str(FIRMWARE_DIR / "copter-heli.parm"), "--autopilot-params", str(parm), "--out", str(first),
                   timeout_s=120)
    assert r.returncode == 0, r.stdout + r.stderr
    # real time: a SITL sped up N times needs the bridge's loop N times faster on the wall, which a
    # busy 2-core host does not give it (fly then warns that the law ran slower in the firmware's clock)
    fw = start_firmware(tmp_path, JSON_SITL_OVERLAY, parm_files=(parm,), model="json:127.0.0.1", args=("--speedup", "1"))
    phys = None
    try:
        plog = tmp_path / "physics.log"
        phys = _physics(fw, PIPELINE_AIRFRAME, plog)
        wait_for_text(plog, "mixing parameters match", 60, phys)

        def fly(profile, rec, *mission: str) -> str:
            r = heliflight("setup", "--connect", fw.conn(), "--profile", str(profile), "--output", "rates", "--apply",
                           "--yes", timeout_s=180)
            assert r.returncode == 0, r.stdout + r.stderr
            r = heliflight("fly", "--profile", str(profile), "--connect", fw.conn(), *mission, "--output", "rates",
                           "--arm", "--takeoff-alt", "5", "--virtual-rc", "--record", str(rec), timeout_s=400)
            out = r.stdout + r.stderr
            assert r.returncode == 0 and "outcome: complete; fallback LAND confirmed" in out, out[-4000:] + "\n" + fw.tail()
            return out

        fly(first, tmp_path / "identify.hfr", "--mission", "identify", "--controller", "rateloop")
        r = heliflight("identify", str(tmp_path / "identify.hfr"), "--base", str(first), "--out", str(ident),
                       timeout_s=300)
        assert r.returncode == 0, r.stdout + r.stderr
        for axis in ("roll  rate loop:", "pitch rate loop:", "yaw   rate loop:", "heave:"):  # every axis from this flight
            assert axis in r.stdout, r.stdout
        out = fly(ident, tmp_path / "hover.hfr", "--mission", "hover", "--duration", "20")
        assert "of the autopilot's clock" not in out  # the law ran at its rate
        # measured 0.015-0.017 m over 60 s (docs/own_helicopter.md); the bound for a calm hover
        assert _rms_3d(tmp_path / "hover.hfr") <= 0.03
    finally:
        if phys is not None and phys.poll() is None:
            phys.kill()
        fw.stop()
