"""ArduPilot's own heli AUTOTUNE (flight mode 15) on our physics of an airframe, as an owner runs it.

    python tools/firmware_json_autotune.py --airframe xcell60_wang2019 [--axes 3] [--seq 3] \
        [--speedup 3] [--instance 42] [--timeout-s 900] [--out DIR]

Cold boot of the real ArduCopter-heli 4.5.7 SITL firmware (``$HELIFLIGHT_ARDUPILOT_SITL/run.sh``,
``HELI_SITL_MODEL=json:127.0.0.1``) with the airframe's parameter file (``heliflight setup --profile A
--write-parm``: the starting ATC_RAT_* rule of heliflight/bridge/ardupilot_parm.py), the SITL-only
overlay (ARMING_CHECK 0, RPM1_TYPE 0) and AUTOTUNE_AXES / AUTOTUNE_SEQ (+ ``--param``), flying
``heliflight physics``. Then, as a pilot with a transmitter would (pymavlink on the firmware's
SERIAL1, tcp 127.0.0.1:5762+10N, system id 255 = SYSID_MYGCS, RC_CHANNELS_OVERRIDE as the sticks:
RC1-4 1500, collective mid, RC8 motor interlock):

1. GUIDED, arm, interlock on, run-up, NAV_TAKEOFF to ``--alt`` m;
2. LOITER (AUTOTUNE holds position only when entered from LOITER or POSHOLD, mode_autotune.cpp);
3. AUTOTUNE with centred sticks until "AutoTune: Success", "AutoTune: Failed", ``--timeout-s`` of
   wall time, or a drift / height guard; every STATUSTEXT is logged with wall and sim time;
4. on success: descend *in AUTOTUNE* with the collective stick, interlock off, disarm there: the
   firmware saves the tuned gains only when it is disarmed while still in AUTOTUNE
   (AP_Arming_Copter::disarm -> AC_AutoTune_Heli::save_tuning_gains; leaving the mode, e.g. to LAND,
   calls AC_AutoTune::stop(), which restores the original gains); otherwise LAND mode and disarm;
5. reads ATC_RAT_*, ATC_ANG_*, ATC_ACCEL_*, AUTOTUNE_* back (before and after), prints a JSON
   summary and writes DIR/summary.json, DIR/statustext.log and, when AUTOTUNE completed,
   DIR/<airframe>_autotuned.parm (the generated file with the tuned values).

Loopback only; every process is bounded (``--max-wall-s``) and stopped by its process group at the end.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from firmware_json_flight import ROOT, SITL_OVERLAY, _hf, _wait_text  # noqa: E402

os.environ.setdefault("MAVLINK20", "1")  # RC_CHANNELS_OVERRIDE with 18 channels
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
GUIDED, LOITER, LAND, AUTOTUNE = 4, 5, 9, 15
MODE_NAMES = {0: "STABILIZE", 2: "ALT_HOLD", 4: "GUIDED", 5: "LOITER", 9: "LAND", 15: "AUTOTUNE", 16: "POSHOLD"}
INTERLOCK_CH = 8
EKF_POS_OK, EKF_CONST_POS = 16, 128  # EKF_STATUS_REPORT flags: horiz_pos_abs, const_pos_mode
AXES = ("RLL", "PIT", "YAW")
GAIN_PARAMS = ([f"ATC_RAT_{a}_{k}" for a in AXES for k in ("P", "I", "D", "FF", "FLTT", "SMAX")]
               + [f"ATC_ANG_{a}_P" for a in AXES]
               + ["ATC_ACCEL_R_MAX", "ATC_ACCEL_P_MAX", "ATC_ACCEL_Y_MAX", "ATC_RATE_FF_ENAB"])
AUTOTUNE_PARAMS = ["AUTOTUNE_AXES", "AUTOTUNE_SEQ", "AUTOTUNE_FRQ_MIN", "AUTOTUNE_FRQ_MAX", "AUTOTUNE_GN_MAX",
                   "AUTOTUNE_VELXY_P"]


class Pilot:
    """One MAVLink link to the firmware: sticks, heartbeats, telemetry and the STATUSTEXT log."""

    def __init__(self, conn: str, log_path: Path):
        self.m = mavutil.mavlink_connection(conn, source_system=255, source_component=190, dialect="ardupilotmega",
                                            autoreconnect=False, retries=3)
        self.t0 = time.monotonic()
        self.rc = {1: 1500, 2: 1500, 3: 1500, 4: 1500, INTERLOCK_CH: 1000}
        self.last_rc = self.last_hb = -1e9
        self.msgs: list[dict] = []
        self.log = open(log_path, "w", buffering=1)
        self.mode = self.armed = None
        self.boot_ms = 0
        self.pos = None  # LOCAL_POSITION_NED (x, y, z)
        self.vel = None
        self.att = None
        self.ekf_flags = None
        self.landed_state = None
        self.params: dict[str, float] = {}
        self.acks: dict[int, int] = {}
        self.target = (1, 1)

    def wall(self) -> float:
        return time.monotonic() - self.t0

    def pump(self, dt: float = 0.05) -> None:
        end = time.monotonic() + dt
        while True:
            now = time.monotonic()
            if now - self.last_hb > 1.0:
                self.m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self.last_hb = now
            if now - self.last_rc > 0.1:
                ch = [self.rc.get(i, 0) for i in range(1, 19)]
                self.m.mav.rc_channels_override_send(*self.target, *ch)
                self.last_rc = now
            msg = self.m.recv_match(blocking=True, timeout=max(0.0, min(0.02, end - now)))
            if msg is not None:
                self._handle(msg)
            if time.monotonic() >= end:
                return

    def _handle(self, msg) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != mavlink.MAV_TYPE_GCS:
            self.target = (msg.get_srcSystem(), 1)
            self.mode = msg.custom_mode
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif t == "STATUSTEXT":
            rec = {"wall_s": round(self.wall(), 2), "sim_s": round(self.boot_ms / 1000, 2), "severity": msg.severity,
                   "text": msg.text}
            self.msgs.append(rec)
            self.log.write(f"{rec['wall_s']:9.2f} wall  {rec['sim_s']:9.2f} sim  [{msg.severity}] {msg.text}\n")
        elif t == "SYSTEM_TIME":
            self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
        elif t == "LOCAL_POSITION_NED":
            self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
            self.pos, self.vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        elif t == "ATTITUDE":
            self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
            self.att = (msg.roll, msg.pitch, msg.yaw)
        elif t == "EKF_STATUS_REPORT":
            self.ekf_flags = msg.flags
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif t == "PARAM_VALUE":
            self.params[msg.param_id] = msg.param_value
        elif t == "COMMAND_ACK":
            self.acks[msg.command] = msg.result

    def note(self, text: str) -> None:
        self.log.write(f"{self.wall():9.2f} wall  {self.boot_ms / 1000:9.2f} sim  -- {text}\n")

    def wait(self, what: str, cond, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.pump(0.1)
            if cond():
                return
        raise RuntimeError(f"timed out ({timeout_s:g} s) waiting for {what}; last messages: "
                           f"{[m['text'] for m in self.msgs[-8:]]}")

    def command(self, cmd: int, *p: float, timeout_s: float = 5.0) -> int | None:
        p = list(p) + [0.0] * (7 - len(p))
        self.acks.pop(cmd, None)
        for _ in range(3):
            self.m.mav.command_long_send(*self.target, cmd, 0, *p)
            end = time.monotonic() + timeout_s / 3
            while time.monotonic() < end and cmd not in self.acks:
                self.pump(0.05)
            if cmd in self.acks:
                return self.acks[cmd]
        return None

    def set_mode(self, mode: int, timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.m.mav.set_mode_send(self.target[0], mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            t = time.monotonic() + 1.0
            while time.monotonic() < t:
                self.pump(0.05)
                if self.mode == mode:
                    self.note(f"mode {MODE_NAMES.get(mode, mode)}")
                    return
        raise RuntimeError(f"mode {MODE_NAMES.get(mode, mode)} refused; last messages: "
                           f"{[m['text'] for m in self.msgs[-8:]]}")

    def read_params(self, names: list[str], timeout_s: float = 20.0) -> dict[str, float | None]:
        for n in names:
            self.params.pop(n, None)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            missing = [n for n in names if n not in self.params]
            if not missing:
                break
            for n in missing[:20]:
                self.m.mav.param_request_read_send(*self.target, n.encode(), -1)
            self.pump(0.5)
        return {n: (round(self.params[n], 6) if n in self.params else None) for n in names}

    def close(self) -> None:
        for i in range(1, 19):
            self.rc[i] = 0
        try:
            self.last_rc = -1e9
            self.pump(0.05)
            self.m.close()
        except Exception:
            pass
        self.log.close()


def _start(a, work: Path):
    fw_dir = Path(os.environ.get("HELIFLIGHT_ARDUPILOT_SITL", ROOT.parent / "shared" / "ardupilot-sitl"))
    parm = work / f"{a.airframe}.parm"
    r = _hf("setup", "--profile", a.airframe, "--write-parm", str(parm), timeout_s=60)
    if r.returncode:
        raise RuntimeError(r.stderr)
    overlay = SITL_OVERLAY + f"AUTOTUNE_AXES {a.axes}\nAUTOTUNE_SEQ {a.seq}\n" + "".join(f"{p}\n" for p in a.param)
    (work / "overlay.parm").write_text(overlay)
    env = {**os.environ, "HELI_SITL_MODEL": "json:127.0.0.1", "HELI_SITL_DEFAULTS": f"{parm},{work / 'overlay.parm'}"}
    procs = []
    with open(work / "firmware.log", "wb") as flog:
        procs.append(subprocess.Popen(["timeout", "-s", "KILL", str(int(a.max_wall_s)), str(fw_dir / "run.sh"),
                                       str(a.instance), str(work / "run"), "--speedup", str(a.speedup)],
                                      stdout=flog, stderr=subprocess.STDOUT, env=env, start_new_session=True))
    plog = work / "physics.log"
    with open(plog, "w") as pl:
        procs.append(subprocess.Popen(["timeout", "-s", "KILL", str(int(a.max_wall_s)), sys.executable, "-u", "-m",
                                       "heliflight", "physics", "--airframe", a.airframe, "--ardupilot-json",
                                       f"127.0.0.1:{9002 + 10 * a.instance}", "--wind-m-s", str(a.wind_m_s),
                                       "--wind-from-deg", str(a.wind_from_deg), "--seed", str(a.seed)],
                                      stdout=pl, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True))
    return parm, procs, plog


def _horiz(p, q) -> float:
    return math.hypot(p[0] - q[0], p[1] - q[1])


def run(a, work: Path, res: dict) -> dict:
    t_start = time.monotonic()
    res |= {"airframe": a.airframe, "axes": a.axes, "seq": a.seq, "speedup": a.speedup, "completed": False,
                 "saved": False, "dir": str(work)}
    parm, procs, plog = _start(a, work)
    p = None
    try:
        _wait_text(plog, "mixing parameters match", 90, procs[1])
        p = Pilot(f"tcp:127.0.0.1:{5762 + 10 * a.instance}", work / "statustext.log")
        p.wait("a heartbeat", lambda: p.mode is not None, 30)
        for msg_id, hz in ((mavlink.MAVLINK_MSG_ID_ATTITUDE, 10), (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10),
                           (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2), (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2),
                           (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 2)):
            p.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz, timeout_s=3)
        before = p.read_params(GAIN_PARAMS + AUTOTUNE_PARAMS + ["SYSID_MYGCS", "H_RSC_RUNUP_TIME"])
        res["before"] = before
        if before.get("SYSID_MYGCS") not in (None, 255):
            raise RuntimeError(f"SYSID_MYGCS = {before['SYSID_MYGCS']}: overrides from 255 would be ignored")
        p.wait("the EKF's position estimate", lambda: p.ekf_flags is not None and p.pos is not None
               and p.ekf_flags & EKF_POS_OK and not p.ekf_flags & EKF_CONST_POS, 120)
        p.note(f"EKF flags {p.ekf_flags}")
        p.set_mode(GUIDED)
        p.rc[INTERLOCK_CH] = 1000
        p.pump(1.0)
        r = p.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        p.wait("arming", lambda: p.armed, 15)
        p.note(f"armed (ack {r})")
        p.rc[INTERLOCK_CH] = 2000
        p.pump((before.get("H_RSC_RUNUP_TIME") or 10) / a.speedup + 4.0)
        for _ in range(20):
            r = p.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, a.alt)
            if r == mavlink.MAV_RESULT_ACCEPTED:
                break
            p.pump(1.0)
        p.note(f"take-off to {a.alt} m (ack {r})")
        p.wait(f"{a.alt} m", lambda: p.pos is not None and -p.pos[2] > 0.9 * a.alt, 120)
        p.pump(3.0)
        p.set_mode(LOITER)
        p.pump(4.0)
        home_hover = p.pos
        res["hover_before_autotune_ned_m"] = [round(v, 2) for v in home_hover]
        p.set_mode(AUTOTUNE)
        at_start = p.pos
        t_at, sim_at = time.monotonic(), p.boot_ms / 1000
        max_drift = 0.0
        alt_lo = alt_hi = -at_start[2]
        outcome = "timeout"
        n_seen = len(p.msgs)
        while time.monotonic() - t_at < a.timeout_s:
            p.pump(0.2)
            d = _horiz(p.pos, at_start)
            max_drift = max(max_drift, d)
            alt_lo, alt_hi = min(alt_lo, -p.pos[2]), max(alt_hi, -p.pos[2])
            texts = [m["text"] for m in p.msgs[n_seen:]]
            n_seen = len(p.msgs)
            if any("AutoTune: Success" in t for t in texts):
                outcome = "success"
                break
            if any("AutoTune: Failed" in t for t in texts):
                outcome = "failed"
                break
            if sum("failing to level" in m["text"] for m in p.msgs) >= a.max_level_fails:
                outcome = f"'AutoTune: failing to level, please tune manually' {a.max_level_fails} times"
                break
            if p.mode != AUTOTUNE:
                outcome = f"left AUTOTUNE (mode {MODE_NAMES.get(p.mode, p.mode)})"
                break
            if d > a.max_drift_m:
                outcome = f"drifted {d:.1f} m > {a.max_drift_m:g} m"
                break
            if -p.pos[2] < a.min_alt_m:
                outcome = f"height {-p.pos[2]:.1f} m < {a.min_alt_m:g} m"
                break
        p.note(f"AUTOTUNE ended: {outcome}")
        res.update(outcome=outcome, completed=outcome == "success",
                   autotune_wall_s=round(time.monotonic() - t_at, 1),
                   autotune_sim_s=round(p.boot_ms / 1000 - sim_at, 1),
                   autotune_max_drift_m=round(max_drift, 2), autotune_alt_range_m=[round(alt_lo, 2), round(alt_hi, 2)])
        if outcome == "success" and p.mode == AUTOTUNE:
            p.pump(2.0)
            p.rc[3] = 1250  # collective stick down: AUTOTUNE (mode SUCCESS) descends at the pilot's rate
            p.wait("touch-down in AUTOTUNE", lambda: p.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
                   or (-p.pos[2] < 0.3 and abs(p.vel[2]) < 0.1), 240)
            p.rc[3] = 1000
            p.pump(3.0)
            p.rc[INTERLOCK_CH] = 1000
            p.pump(2.0)
            r = p.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            if r != mavlink.MAV_RESULT_ACCEPTED:
                p.note(f"disarm ack {r}: forcing (on the ground, still in AUTOTUNE)")
                p.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
            p.wait("disarm", lambda: not p.armed, 20)
            p.note(f"disarmed in mode {MODE_NAMES.get(p.mode, p.mode)}")
            p.pump(2.0)
            res["saved"] = any("AutoTune: Saved gains" in m["text"] for m in p.msgs)
        else:
            if p.mode != LAND:
                try:
                    p.set_mode(LAND)
                except RuntimeError as e:
                    p.note(str(e))
            try:
                p.wait("landing and disarm", lambda: not p.armed, 240)
            except RuntimeError as e:
                p.note(str(e))
                p.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
        p.pump(1.0)
        after = p.read_params(GAIN_PARAMS + AUTOTUNE_PARAMS)
        res["after"] = after
        res["changed"] = {k: [before.get(k), v] for k, v in after.items()
                          if before.get(k) is not None and v is not None and abs(v - before[k]) > 1e-6}
        if res["completed"]:
            out = Path(a.out) / f"{a.airframe}_autotuned.parm"
            out.write_text(_autotuned_parm(parm.read_text(), res, a))
            res["autotuned_parm"] = str(out)
        return res
    finally:
        if p is not None:
            res["messages"] = p.msgs
            res["sim_s"] = round(p.boot_ms / 1000, 1)
            p.close()
        res["wall_s"] = round(time.monotonic() - t_start, 1)
        for pr in reversed(procs):
            if pr.poll() is None:
                os.killpg(pr.pid, signal.SIGKILL)
                pr.wait(10)


def _autotuned_parm(text: str, res: dict, a) -> str:
    """The generated file, each value AUTOTUNE changed replaced in place, the rest appended."""
    changed = dict(res["changed"])
    lines = []
    for ln in text.splitlines():
        m = re.match(r"^(\w+)\s+\S+", ln)
        if m and m.group(1) in changed:
            old, new = changed.pop(m.group(1))
            lines.append(f"{m.group(1)} {new:g}  # ArduPilot AUTOTUNE (was {old:g}; {ln.split('#', 1)[-1].strip()})")
        else:
            lines.append(ln)
    head = [f"# AUTOTUNE (ArduCopter-heli 4.5.7 SITL firmware on heliflight physics of {a.airframe}; not hardware):",
            f"# AUTOTUNE_AXES {a.axes}, AUTOTUNE_SEQ {a.seq}{''.join(', ' + x for x in a.param)}; "
            "tools/firmware_json_autotune.py; every value AUTOTUNE saved is marked 'ArduPilot AUTOTUNE'"]
    tail = ["# saved by AUTOTUNE, not in the generated file (was: copter-heli.parm / firmware default)"] if changed else []
    tail += [f"{k} {new:g}  # ArduPilot AUTOTUNE (was {old:g})" for k, (old, new) in changed.items()
             if not k.startswith("AUTOTUNE_")]
    return "\n".join(head + lines + tail) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--airframe", required=True)
    ap.add_argument("--instance", type=int, default=42)
    ap.add_argument("--speedup", type=float, default=3.0, help="firmware --speedup (at most 3 here)")
    ap.add_argument("--axes", type=int, default=3, help="AUTOTUNE_AXES: roll 1, pitch 2, yaw 4")
    ap.add_argument("--seq", type=int, default=3,
                    help="AUTOTUNE_SEQ: VFF 1, rate D/P incl. max gain 2, angle P 4, max gain only 8, tune check 16")
    ap.add_argument("--timeout-s", type=float, default=900.0, help="wall seconds AUTOTUNE may run")
    ap.add_argument("--max-wall-s", type=float, default=None, help="hard bound on every process (default timeout + 600)")
    ap.add_argument("--alt", type=float, default=10.0, help="take-off height (m)")
    ap.add_argument("--max-drift-m", type=float, default=40.0)
    ap.add_argument("--min-alt-m", type=float, default=3.0)
    ap.add_argument("--max-level-fails", type=int, default=6,
                    help="give up after this many 'failing to level' warnings (the firmware sends one per 5 s)")
    ap.add_argument("--wind-m-s", type=float, default=0.0)
    ap.add_argument("--wind-from-deg", type=float, default=90.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--param", action="append", default=[], metavar="'NAME VALUE'",
                    help="more parameters for the boot (repeatable), e.g. 'AUTOTUNE_FRQ_MAX 100'")
    ap.add_argument("--out", default=None, metavar="DIR")
    a = ap.parse_args()
    if a.speedup > 3:
        ap.error("--speedup at most 3 (shared machine)")
    a.max_wall_s = a.max_wall_s or a.timeout_s + 600
    out = Path(a.out or f"autotune-{a.airframe}").resolve()
    out.mkdir(parents=True, exist_ok=True)
    a.out = str(out)
    res: dict = {}
    try:
        run(a, out, res)
    except (Exception, KeyboardInterrupt) as e:  # keep what we have
        res["error"] = f"{type(e).__name__}: {e}"
    (out / "summary.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res))
    return 0 if res.get("completed") else (2 if "error" in res else 1)


if __name__ == "__main__":
    sys.exit(main())
