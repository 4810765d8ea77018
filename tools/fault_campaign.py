"""Faults injected mid-flight into the real firmware (ArduCopter-heli 4.5.7 SITL), each on its own
cold boot: what the bridge did, what the autopilot then did, the time to hand-back and the record.

Each scenario: ``heliflight setup --output rates --apply``, then ``heliflight fly --output rates``
with the firmware helicopter's profile (its rateloop law), ``--arm --takeoff-alt 5 --virtual-rc``,
a 60 s hover, through a loopback relay (it can black-hole the link); 3 s after the take-over the fault
is injected by another GCS on SERIAL1, by a signal to the bridge or by the relay. Pass = the bridge
stopped commanding, the autopilot is in a mode of its own or of the fallback (not GUIDED) or
disarmed, and the record is closed and holds the hand-back.

    python tools/fault_campaign.py [--only NAME ...] [--parallel N] [--out docs/fault_campaign.md]

Needs HELIFLIGHT_ARDUPILOT_SITL (default ../shared/ardupilot-sitl).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HELIFLIGHT_ARDUPILOT_SITL", str((ROOT.parent / "shared" / "ardupilot-sitl").resolve()))

from bridge_helpers import BlackholeRelay  # noqa: E402
from firmware import heliflight, spawn_heliflight, start_firmware, wait_for_text  # noqa: E402

PROFILE = str(ROOT / "hardware_profiles" / "ardupilot_sitl_heli.yaml")
MODES = {0: "STABILIZE", 2: "ALT_HOLD", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND", 3: "AUTO", 17: "BRAKE"}
BATTERY_OVERLAY = "BATT_MONITOR 4\nBATT_LOW_VOLT 10.5\nBATT_FS_LOW_ACT 1\n"  # LAND on a low battery


def _param(gcs, name: str, value: float) -> None:
    gcs.mav.param_set_send(1, 1, name.encode(), float(value), 9)


def _stream_10hz(gcs) -> None:
    for mid in (30, 32):  # ATTITUDE, LOCAL_POSITION_NED: another GCS slows them to 10 Hz
        gcs.mav.command_long_send(1, 1, 511, 0, mid, 1e5, 0, 0, 0, 0, 0)


@dataclass(frozen=True)
class Fault:
    name: str
    what: str
    expect: str
    inject: object  # (ctx) -> None
    overlay: str = ""


def _signal_stall(seconds: float):
    def inject(ctx) -> None:
        os.kill(ctx["proc"].pid, signal.SIGSTOP)
        time.sleep(seconds)
        os.kill(ctx["proc"].pid, signal.SIGCONT)
    return inject


FAULTS = [
    Fault("gps_loss", "SIM_GPS_DISABLE 1", "bridge: estimate degraded -> LAND", lambda c: _param(c["gcs"], "SIM_GPS_DISABLE", 1)),
    Fault("gps_glitch", "SIM_GPS_GLITCH_X 0.0003 (~33 m)", "bridge or autopilot hands over",
          lambda c: _param(c["gcs"], "SIM_GPS_GLITCH_X", 0.0003)),
    Fault("rc_loss_virtual", "SIM_RC_FAIL 1 (the virtual RC holds the sticks)", "no change or the autopilot's RC failsafe",
          lambda c: _param(c["gcs"], "SIM_RC_FAIL", 1)),
    Fault("battery", "SIM_BATT_VOLTAGE 10 (BATT_FS_LOW_ACT 1)", "autopilot LAND; bridge stops",
          lambda c: _param(c["gcs"], "SIM_BATT_VOLTAGE", 10.0), BATTERY_OVERLAY),
    Fault("compass", "SIM_MAG1_FAIL 1", "the autopilot's EKF copes or fails over", lambda c: _param(c["gcs"], "SIM_MAG1_FAIL", 1)),
    Fault("stall_0.2", "SIGSTOP 0.2 s", "bridge: loop stalled -> LAND", _signal_stall(0.2)),
    Fault("stall_1", "SIGSTOP 1 s", "bridge: loop stalled -> LAND", _signal_stall(1.0)),
    Fault("stall_3", "SIGSTOP 3 s", "bridge: loop stalled -> LAND", _signal_stall(3.0)),
    Fault("blackhole_0.2", "link silent 0.2 s", "bridge: stale -> LAND (requested until confirmed)", lambda c: c["relay"].blackhole(0.2)),
    Fault("blackhole_1", "link silent 1 s", "bridge: stale -> LAND (requested until confirmed)", lambda c: c["relay"].blackhole(1.0)),
    Fault("blackhole_5", "link silent 5 s", "bridge: stale -> LAND once the link is back, or the GCS failsafe", lambda c: c["relay"].blackhole(5.0)),
    Fault("slow_telemetry", "another GCS sets ATTITUDE and LOCAL_POSITION_NED to 10 Hz", "bridge asks again or hands back",
          lambda c: _stream_10hz(c["gcs"])),
    Fault("reboot", "MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (forced) in flight", "link lost: nothing to send",
          lambda c: c["gcs"].mav.command_long_send(1, 1, 246, 0, 1, 0, 0, 0, 0, 20190226, 0)),
    *(Fault(f"signal_{sig.name}", f"{sig.name} to the bridge", "the failsafe hand-back, exit 128 + signal",
            lambda c, sig=sig: c["proc"].send_signal(sig)) for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)),
]


def _mode_after(gcs, wait_s: float = 3.0) -> str:
    """The firmware's mode and armed state, read on the other GCS's link (SERIAL1 takes one client)."""

    def closed():
        raise OSError("the firmware closed the link")

    gcs.handle_eof = gcs.handle_disconnect = closed  # pymavlink would print "EOF on TCP socket" and go on
    hb, armed = None, None
    t_end = time.monotonic() + wait_s
    while time.monotonic() < t_end:
        try:
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
        except OSError:  # the firmware rebooted: its socket went away
            return "link to the firmware closed (rebooted)"
        if m is not None and m.get_srcSystem() == 1:
            hb, armed = m.custom_mode, bool(m.base_mode & 128)
    return "?" if hb is None else f"{MODES.get(hb, hb)}{'' if armed else ', disarmed'}"


def run(fault: Fault, tmp: Path) -> dict:
    from heliflight.recorder import read_record

    fw = start_firmware(tmp / fault.name, fault.overlay)
    row = {"fault": fault.name, "what": fault.what, "expect": fault.expect}
    try:
        r = heliflight("setup", "--connect", fw.conn(), "--profile", PROFILE, "--output", "rates", "--apply",
                       timeout_s=180)
        if r.returncode != 0:
            return {**row, "outcome": f"setup failed: {(r.stdout + r.stderr)[-300:]}", "ok": False}
        gcs = fw.client()  # the other GCS, connected before the flight (its connection is not the fault)
        relay = BlackholeRelay(fw.port)
        log, rec, js = tmp / f"{fault.name}.log", tmp / f"{fault.name}.hfr", tmp / f"{fault.name}.json"
        proc = spawn_heliflight("fly", "--profile", PROFILE, "--connect", f"tcp:127.0.0.1:{relay.port}",
                                "--mission", "hover", "--duration", "60", "--output", "rates", "--arm",
                                "--takeoff-alt", "5", "--virtual-rc", "--record", str(rec), "--json", str(js),
                                log_path=log)
        wait_for_text(log, "confirmed: flying", 300, proc)
        time.sleep(3.0)
        ctx = {"proc": proc, "relay": relay, "gcs": gcs, "fw": fw}
        t_inj = time.monotonic()
        fault.inject(ctx)
        try:
            handed = wait_for_text(log, "FAILSAFE", 70, proc) - t_inj
        except AssertionError:
            handed = None
        try:
            rc = proc.wait(timeout=200)
        except Exception:
            proc.kill()
            rc = "killed after 200 s"
        text = log.read_text()
        outcome = next((ln for ln in text.splitlines() if ln.startswith("outcome:")), text.strip().splitlines()[-1][:200])
        cause = json.loads(js.read_text()).get("cause") if js.exists() else None
        mode = _mode_after(gcs)
        try:
            rr = read_record(rec)
            record = "closed" if rr.complete else f"NOT closed ({rr.problem})"
            handback = [e["message"] for e in rr.events if e["kind"] in ("failsafe", "mode")][-3:]
        except Exception as exc:
            record, handback = f"unreadable ({exc})", []
        ok = (record == "closed" and not mode.startswith("GUIDED") and "fallback" in " ".join(handback + [outcome]) or
              (record == "closed" and cause == "link_lost") or (record == "closed" and "disarmed" in mode))
        return {**row, "exit": rc, "cause": cause, "outcome": outcome, "to_failsafe_s": handed,
                "autopilot_after": mode, "record": record, "ok": bool(ok)}
    finally:
        fw.stop()


def table(rows: list[dict]) -> str:
    out = ["| fault | injected | expected | bridge outcome (cause) | fault -> hand-back | autopilot after | record | pass |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t = r.get("to_failsafe_s")
        out.append(f"| {r['fault']} | {r['what']} | {r['expect']} | {r.get('outcome', '')} ({r.get('cause')}) | "
                   f"{'-' if t is None else f'{t:.2f} s'} | {r.get('autopilot_after', '')} | {r.get('record', '')} | "
                   f"{'yes' if r.get('ok') else 'NO'} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", default=[f.name for f in FAULTS])
    ap.add_argument("--parallel", type=int, default=4)
    ap.add_argument("--out", default=None, help="write the table (Markdown) here")
    a = ap.parse_args()
    faults = [f for f in FAULTS if f.name in a.only]
    with tempfile.TemporaryDirectory() as d, ThreadPoolExecutor(a.parallel) as pool:
        rows = list(pool.map(lambda f: run(f, Path(d)), faults))
    text = table(rows)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    return 0 if all(r.get("ok") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
