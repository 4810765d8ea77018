"""One flight of the real ArduCopter-heli firmware on our physics of an airframe, end to end.

    python tools/firmware_json_flight.py --airframe trex250_ppc --mission hover --duration 30 \
        [--output position|rates|actuators] [--controller LAW] [--profile P] [--wind-m-s 5] [--speedup 4] \
        [--keep DIR] [--json F]

Cold boot of ``$HELIFLIGHT_ARDUPILOT_SITL/run.sh`` (default ../shared/ardupilot-sitl) with
``HELI_SITL_MODEL=json:127.0.0.1``, the airframe's parameter file (``heliflight setup --write-parm``)
and the SITL-only overlay (ARMING_CHECK 0; RPM1_TYPE 0: the JSON interface carries no rotor speed),
``heliflight physics``, ``heliflight setup --apply``, ``heliflight fly --arm --takeoff-alt 5
--virtual-rc --record``, ``heliflight analyze``. Prints one line of metrics; every process is bounded
and stopped at the end. ``--profile`` flies another profile than the physics' airframe (identified ones).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SITL_OVERLAY = "ARMING_CHECK 0\nRPM1_TYPE 0\n"
BUILTIN = "builtin"  # --airframe builtin: the firmware's own SIM_Helicopter (--profile names the profile flown)


def _hf(*args: str, timeout_s: float, log: Path | None = None) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "heliflight", *args], capture_output=True, text=True, timeout=timeout_s,
                       cwd=ROOT)
    if log is not None:
        log.write_text(r.stdout + r.stderr)
    return r


def _wait_text(path: Path, text: str, timeout_s: float, proc: subprocess.Popen) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    raise RuntimeError(f"'{text}' not seen in {path}:\n{path.read_text(errors='replace')[-2000:] if path.exists() else ''}")


def _wait_port(port: int, timeout_s: float, proc: subprocess.Popen) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and proc.poll() is None:
        with socket.socket() as sk:
            if sk.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise RuntimeError(f"the firmware did not open tcp:127.0.0.1:{port}")


def fly(a, work: Path) -> dict:
    """One cold-boot flight; ``a.airframe`` ``builtin``: the firmware's own helicopter (no physics)."""
    fw_dir = Path(os.environ.get("HELIFLIGHT_ARDUPILOT_SITL", ROOT.parent / "shared" / "ardupilot-sitl"))
    builtin = a.airframe == BUILTIN
    overlay = work / "overlay.parm"
    overlay.write_text(("ARMING_CHECK 0\n" if builtin else SITL_OVERLAY) + "".join(f"{p}\n" for p in a.param))
    env = {**os.environ, "HELI_SITL_DEFAULTS": str(overlay)}
    if not builtin:
        parm = work / f"{a.airframe}.parm"
        r = _hf("setup", "--profile", a.airframe, "--write-parm", str(parm), timeout_s=60)
        if r.returncode:
            raise RuntimeError(r.stderr)
        env |= {"HELI_SITL_MODEL": "json:127.0.0.1", "HELI_SITL_DEFAULTS": f"{parm},{overlay}"}
    if builtin and a.wind_m_s:
        overlay.write_text(overlay.read_text() + f"SIM_WIND_SPD {a.wind_m_s:g}\nSIM_WIND_DIR {a.wind_from_deg:g}\n"
                           "SIM_WIND_TURB 1\n")
    procs = []
    try:
        with open(work / "firmware.log", "wb") as flog:
            fw = subprocess.Popen([str(fw_dir / "run.sh"), str(a.instance), str(work / "run"), "--speedup", str(a.speedup)],
                                  stdout=flog, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        procs.append(fw)
        if builtin:
            _wait_port(5763 + 10 * a.instance, 30, fw)
        else:
            plog = work / "physics.log"
            with open(plog, "w") as pl:
                phys = subprocess.Popen([sys.executable, "-u", "-m", "heliflight", "physics", "--airframe", a.airframe,
                                         "--ardupilot-json", f"127.0.0.1:{9002 + 10 * a.instance}", "--wind-m-s",
                                         str(a.wind_m_s), "--wind-from-deg", str(a.wind_from_deg), "--seed", str(a.seed)],
                                        stdout=pl, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)
            procs.append(phys)
            _wait_text(plog, "mixing parameters match", 60, phys)
        conn = f"tcp:127.0.0.1:{5760 + 10 * a.instance}"
        if builtin and not a.profile:
            raise RuntimeError("--airframe builtin needs --profile (the profile flown)")
        profile = a.profile or a.airframe
        r = _hf("setup", "--connect", conn, "--profile", profile, "--output", a.output, "--apply", "--yes",
                timeout_s=180, log=work / "setup.log")
        if r.returncode:
            raise RuntimeError(f"setup failed:\n{r.stdout[-2000:]}{r.stderr}")
        rec = work / f"{a.mission.replace(':', '_')}.hfr"
        cmd = ["fly", "--profile", profile, "--connect", conn, "--mission", a.mission, "--output", a.output, "--arm",
               "--takeoff-alt", "5", "--virtual-rc", "--record", str(rec)]
        cmd += ["--duration", str(a.duration)] if a.duration else []
        cmd += ["--controller", a.controller] if a.controller else []
        cmd += ["--json", str(work / "fly.json")]
        r = _hf(*cmd, timeout_s=900, log=work / "fly.log")
        out = r.stdout + r.stderr
        res = {"airframe": a.airframe, "profile": profile, "mission": a.mission, "output": a.output,
               "controller": a.controller, "wind_m_s": a.wind_m_s, "fly_rc": r.returncode,
               "outcome": (re.findall(r"^outcome: (.*)$", out, re.M) or [out.strip().splitlines()[-1] if out.strip() else ""])[-1]}
        if (work / "fly.json").exists():  # the law's rate in the firmware's clock (at --speedup the host may lag)
            loop = json.loads((work / "fly.json").read_text()).get("loop") or {}
            res["loop_rate_autopilot_clock_hz"] = loop.get("rate_autopilot_clock_hz")
        if rec.exists():
            m = work / "metrics.json"
            _hf("analyze", str(rec), "--json", str(m), timeout_s=300)
            if m.exists():
                met = json.loads(m.read_text())
                met = met[0] if isinstance(met, list) else met
                met = next(iter(met.values())) if "rms_error_m" not in met and len(met) == 1 else met
                res["metrics"] = {k: met.get(k) for k in ("rms_error_m", "rms_error_3d_m", "max_error_m", "n_failsafes") if k in met}
        return res
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--airframe", required=True)
    ap.add_argument("--profile", default=None, help="profile flown (default: the airframe's)")
    ap.add_argument("--mission", default="hover")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--output", default="position", choices=("position", "rates", "actuators"))
    ap.add_argument("--controller", default=None)
    ap.add_argument("--wind-m-s", type=float, default=0.0)
    ap.add_argument("--wind-from-deg", type=float, default=90.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speedup", type=float, default=1.0,
                    help="the firmware's SIM_SPEEDUP (default 1: the law at its rate; at 4 this 2-core host kept it at 25-45 Hz)")
    ap.add_argument("--instance", type=int, default=30)
    ap.add_argument("--param", action="append", default=[], metavar="'NAME VALUE'",
                    help="more SITL parameters for the boot (repeatable)")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep logs, record and firmware run dir here")
    ap.add_argument("--json", default=None, metavar="F")
    a = ap.parse_args()
    work = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="hf-json-"))
    work.mkdir(parents=True, exist_ok=True)
    res = fly(a, work)
    res["dir"] = str(work)
    print(json.dumps(res))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0 if res["fly_rc"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
