"""Record the real firmware's side of the bridge's conversations into tests/data/firmware_tlogs/.

Each scenario boots its own ArduCopter-heli 4.5.7 SITL (HELIFLIGHT_ARDUPILOT_SITL, default
../shared/ardupilot-sitl; tests/firmware.py), runs ``heliflight fly`` as a user would through a
relay that records the firmware's messages as they pass (``Relay``), and keeps the tlog with the
command line and the outcome (``NAME.json``). tests/test_replay_firmware.py
replays them through the bridge in milliseconds. Scenarios, in parallel:

  refused   factory parameters: rates output refused before anything is touched
  flight    setup, then arm (virtual RC: interlock, run-up), take-off, 8 s hover, LAND, disarm
  mode      as flight; another GCS switches to LOITER 2 s after the take-over
  disarm    as flight; another GCS force-disarms 2 s after the take-over
  link      as flight; the firmware is killed 2 s after the take-over
  gps_loss  as flight; another GCS sets SIM_GPS_DISABLE 1 2 s after the take-over

    python tools/record_firmware_tlogs.py [--only NAME ...]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import struct
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("HELIFLIGHT_ARDUPILOT_SITL", str((ROOT.parent / "shared" / "ardupilot-sitl").resolve()))

from firmware import heliflight, spawn_heliflight, start_firmware, wait_for_text  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

OUT = ROOT / "tests" / "data" / "firmware_tlogs"
PROFILE = "xcell60_wang2019"
FLIGHT = ["--mission", "hover", "--output", "position", "--arm", "--takeoff-alt", "5", "--virtual-rc"]


class Relay:
    """A loopback TCP relay between the bridge and the firmware's SERIAL0 that stamps each firmware
    message as it passes (the bridge's own --tlog stamps at its reads, so a pause of the bridge would
    be recorded as a pause of the autopilot). Writes the tlog; the bridge's frames pass unrecorded."""

    def __init__(self, fw_port: int, tlog: Path):
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.fw_port, self.tlog = fw_port, tlog
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        bridge, _ = self.srv.accept()
        fw = socket.create_connection(("127.0.0.1", self.fw_port))
        threading.Thread(target=self._pipe, args=(bridge, fw, None), daemon=True).start()
        self._pipe(fw, bridge, open(self.tlog, "wb"))

    @staticmethod
    def _pipe(src, dst, log) -> None:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                t_us = int(time.time() * 1e6) & ~3
                dst.sendall(data)
                if log is not None:
                    for msg in parser.parse_buffer(data) or []:
                        if msg.get_type() != "BAD_DATA":
                            log.write(struct.pack(">Q", t_us) + msg.get_msgbuf())
                    log.flush()
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
            if log is not None:
                log.close()


def _fly(fw, tmp: Path, name: str, extra: list[str], after_takeover=None) -> dict:
    tlog, log = tmp / f"{name}.tlog", tmp / f"{name}.log"
    relay = Relay(fw.port, tlog)
    args = ["fly", "--profile", PROFILE, "--connect", f"tcp:127.0.0.1:{relay.port}", *extra]
    proc = spawn_heliflight(*args, log_path=log)
    if after_takeover is not None:
        wait_for_text(log, "confirmed: flying", 240, proc)
        time.sleep(2.0)
        after_takeover(fw)
    rc = proc.wait(timeout=300)
    time.sleep(0.5)
    shutil.copy(tlog, OUT / f"{name}.tlog")
    args[args.index("--connect") + 1] = "REPLAY"
    text = log.read_text()
    meta = {"command": "heliflight " + " ".join(args), "exit_code": rc,
            "firmware": "ArduCopter-heli 4.5.7 SITL (built-in heli model), speedup 1",
            "outcome": [ln for ln in text.splitlines() if ln.startswith(("outcome:", "heliflight fly: error"))]}
    (OUT / f"{name}.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def _setup(fw) -> None:
    r = heliflight("setup", "--connect", fw.conn(), "--profile", PROFILE, "--output", "position", "--apply",
                   timeout_s=180)
    if r.returncode != 0:
        raise RuntimeError(r.stdout + r.stderr)


def _gcs_mode_loiter(fw) -> None:
    gcs = fw.client()
    gcs.mav.command_long_send(1, 1, 176, 0, 1, 5, 0, 0, 0, 0, 0)  # MAV_CMD_DO_SET_MODE LOITER


def _gcs_gps_off(fw) -> None:
    gcs = fw.client()
    gcs.mav.param_set_send(1, 1, b"SIM_GPS_DISABLE", 1.0, 9)  # the GPS stops: the fix is lost


def _gcs_force_disarm(fw) -> None:
    gcs = fw.client()
    gcs.mav.command_long_send(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)


def scenario(name: str, tmp: Path) -> dict:
    fw = start_firmware(tmp / name)
    try:
        if name == "refused":
            return _fly(fw, tmp, name, ["--mission", "hover", "--output", "rates"])
        _setup(fw)
        hook = {"mode": _gcs_mode_loiter, "disarm": _gcs_force_disarm, "link": lambda f: f.kill(),
                "gps_loss": _gcs_gps_off}.get(name)
        return _fly(fw, tmp, name, [*FLIGHT, "--duration", "8" if name == "flight" else "60"], hook)
    finally:
        fw.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", default=["refused", "flight", "mode", "disarm", "link", "gps_loss"])
    a = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as d, ThreadPoolExecutor(len(a.only)) as pool:
        futs = {n: pool.submit(scenario, n, Path(d)) for n in a.only}
        for n, f in futs.items():
            meta = f.result()
            print(f"{n}: exit {meta['exit_code']}; {' | '.join(meta['outcome'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
