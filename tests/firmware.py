"""The real ArduCopter-heli firmware as SITL for tests: start, wait for its heartbeat, stop by PID.

Used by the ``test_firmware_*`` modules. The firmware folder comes from the environment variable
HELIFLIGHT_ARDUPILOT_SITL (the folder holding ``run.sh`` and ``arducopter-heli``); without it the
tests skip with ``SKIP_REASON``. Each ``Firmware`` runs in its own run directory (cold boot: no
eeprom.bin = factory parameters) with an overlay file holding only ``ARMING_CHECK 0`` (SITL pre-arm
checks fail on simulated sensors otherwise). Instance numbers are picked from a range whose TCP
ports (5760 + 10*N, +2, +3) are free; several instances boot in parallel with ``start_many``.
"""
from __future__ import annotations

import os
import socket
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ENV = "HELIFLIGHT_ARDUPILOT_SITL"
SKIP_REASON = ("real ArduPilot firmware not available: set HELIFLIGHT_ARDUPILOT_SITL to the folder of "
               "arducopter-heli (../shared/ardupilot-sitl)")
OVERLAY = "ARMING_CHECK 0\n"

_claimed: set[int] = set()
_claim_lock = threading.Lock()


def firmware_dir() -> Path | None:
    d = os.environ.get(ENV)
    if not d:
        return None
    p = Path(d).expanduser().resolve()
    return p if (p / "run.sh").is_file() and (p / "arducopter-heli").is_file() else None


requires_firmware = pytest.mark.skipif(firmware_dir() is None, reason=SKIP_REASON)


def _port_free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def ports_of(instance: int) -> tuple[int, int, int]:
    base = 5760 + 10 * instance
    return base, base + 2, base + 3


def claim_instance(instances: range) -> int:
    """A free instance number from ``instances`` (ports free and not claimed by this process)."""
    with _claim_lock:
        for n in instances:
            if n not in _claimed and all(_port_free(p) for p in ports_of(n)):
                _claimed.add(n)
                return n
    raise RuntimeError(f"no free firmware instance in {instances.start}..{instances.stop - 1} (ports busy)")


@dataclass
class Firmware:
    instance: int
    rundir: Path
    proc: subprocess.Popen
    log_path: Path
    started_s: float = field(default_factory=time.monotonic)

    @property
    def port(self) -> int:
        return ports_of(self.instance)[0]

    @property
    def conn(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_heartbeat(self, timeout_s: float = 20.0) -> None:
        """Connect to SERIAL0, wait for the autopilot's HEARTBEAT, disconnect (one client per port)."""
        from heliflight.bridge.link import Heartbeat, Link, LinkError

        end = time.monotonic() + timeout_s
        last = "no connection"
        while time.monotonic() < end:
            if not self.alive():
                raise RuntimeError(f"firmware instance {self.instance} exited ({self.proc.returncode}):\n{self.tail()}")
            try:
                link = Link(self.conn)
            except LinkError as exc:
                last = str(exc)
                time.sleep(0.2)
                continue
            try:
                t_end = min(end, time.monotonic() + 5.0)
                while time.monotonic() < t_end:
                    m = link.recv(0.2)
                    if isinstance(m, Heartbeat) and not m.is_gcs:
                        return
                last = "connected, no HEARTBEAT"
            finally:
                link.close()
        raise RuntimeError(f"firmware instance {self.instance}: {last} within {timeout_s:g} s\n{self.tail()}")

    def tail(self, lines: int = 30) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return "(no firmware output)"
        text = [t for t in text if t.strip() and "EOF on TCP socket" not in t]
        return "\n".join(text[-lines:])

    def stop(self) -> None:
        """Stop this firmware process by its PID (SIGTERM, then SIGKILL after 5 s)."""
        if self.alive():
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        with _claim_lock:
            _claimed.discard(self.instance)


def start(rundir: Path, instances: range = range(20, 30), cold: bool = True, overlay: str = OVERLAY,
          wait: bool = True) -> Firmware:
    """Start one firmware in ``rundir`` (``cold``: delete eeprom.bin first = factory parameters)."""
    fw_dir = firmware_dir()
    if fw_dir is None:
        pytest.skip(SKIP_REASON)
    rundir = Path(rundir)
    rundir.mkdir(parents=True, exist_ok=True)
    if cold:
        (rundir / "eeprom.bin").unlink(missing_ok=True)
    overlay_path = rundir / "overlay.parm"
    overlay_path.write_text(overlay)
    n = claim_instance(instances)
    log_path = rundir / "firmware.log"
    env = dict(os.environ, HELI_SITL_DEFAULTS=str(overlay_path))
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([str(fw_dir / "run.sh"), str(n), str(rundir)], stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env)
    fw = Firmware(n, rundir, proc, log_path)
    if wait:
        try:
            fw.wait_heartbeat()
        except Exception:
            fw.stop()
            raise
    return fw


def start_many(rundirs: list[Path], instances: range = range(20, 30)) -> list[Firmware]:
    """Start several firmwares at once and wait for all heartbeats (they boot in parallel)."""
    fws = [start(d, instances, wait=False) for d in rundirs]
    errors: list[BaseException] = []

    def wait(fw: Firmware) -> None:
        try:
            fw.wait_heartbeat()
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=wait, args=(fw,)) for fw in fws]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        for fw in fws:
            fw.stop()
        raise errors[0]
    return fws
