"""The real ArduCopter-heli firmware as SITL, for tests: start, connect a second client, stop, kill.

The firmware's folder comes from HELIFLIGHT_ARDUPILOT_SITL (``.ci/run`` sets it to
``../shared/ardupilot-sitl`` when that exists); tests that need it use ``requires_firmware``.
Each instance gets its own number (free TCP ports 5760 + 10 N, + 2, + 3) and run directory (no
eeprom.bin: a cold boot with factory parameters), with the SITL-only overlay ``ARMING_CHECK 0``.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ENV = "HELIFLIGHT_ARDUPILOT_SITL"
FIRMWARE_DIR = Path(os.environ[ENV]) if os.environ.get(ENV) else None
requires_firmware = pytest.mark.skipif(
    FIRMWARE_DIR is None or not (FIRMWARE_DIR / "run.sh").exists(),
    reason=f"real ArduPilot firmware not available: set {ENV} to the folder of arducopter-heli and run.sh "
           f"(../shared/ardupilot-sitl)",
)
OVERLAY = "ARMING_CHECK 0\n"  # the SITL's simulated accelerometers fail the pre-arm checks otherwise
_lock = threading.Lock()
_taken: set[int] = set()


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(first: int = 40, last: int = 99) -> int:
    """An instance number whose three TCP ports are free (and not handed out in this process).
    ``HELIFLIGHT_FW_INSTANCES=FIRST-LAST`` sets the range instead (a machine shared by several users)."""
    if os.environ.get("HELIFLIGHT_FW_INSTANCES"):
        lo, _, hi = os.environ["HELIFLIGHT_FW_INSTANCES"].partition("-")
        first, last = int(lo), int(hi or lo)
    with _lock:
        for i in range(first, last + 1):
            base = 5760 + 10 * i
            if i not in _taken and all(_port_free(base + k) for k in (0, 2, 3)):
                _taken.add(i)
                return i
    raise RuntimeError("no free firmware instance number")


@dataclass
class Firmware:
    instance: int
    rundir: Path
    proc: subprocess.Popen
    log_path: Path
    extra_parm: str = ""
    clients: list = field(default_factory=list)

    @property
    def port(self) -> int:
        return 5760 + 10 * self.instance

    def conn(self, serial: int = 0) -> str:
        """Connection string of SERIAL0 (the bridge) or SERIAL1 (a second client)."""
        return f"tcp:127.0.0.1:{self.port + (0 if serial == 0 else 2)}"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """kill -9, as a crashed autopilot."""
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)

    def stop(self) -> None:
        for c in self.clients:
            c.close()
        self.clients.clear()
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.kill()

    def tail(self, n: int = 30) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def client(self, serial: int = 1):
        """A pymavlink connection (sysid 250, another GCS) on SERIAL1, heartbeat seen."""
        from pymavlink import mavutil

        m = mavutil.mavlink_connection(self.conn(serial), source_system=250, source_component=190,
                                       autoreconnect=False, retries=3)
        if m.wait_heartbeat(timeout=10) is None:
            raise RuntimeError(f"no heartbeat from the firmware on {self.conn(serial)}:\n{self.tail()}")
        self.clients.append(m)
        return m


def start_firmware(tmp_path: Path, extra_parm: str = "", parm_files: tuple[Path, ...] = (), model: str | None = None,
                   args: tuple[str, ...] = ()) -> Firmware:
    """Boot a fresh firmware instance (returns once its SERIAL0 port accepts a connection; on
    external physics at once, as the firmware waits for the physics before it opens them).

    ``parm_files`` load before the overlay; ``model`` e.g. ``json:127.0.0.1`` (external physics on
    UDP 9002 + 10 x instance); ``args`` more firmware arguments (``--speedup 4``)."""
    inst = free_instance()
    rundir = tmp_path / f"fw{inst}"
    rundir.mkdir(parents=True, exist_ok=True)
    overlay = rundir / "overlay.parm"
    overlay.write_text(OVERLAY + extra_parm)
    log_path = rundir / "firmware.log"
    env = {**os.environ, "HELI_SITL_DEFAULTS": ",".join([*(str(p) for p in parm_files), str(overlay)])}
    if model is not None:
        env["HELI_SITL_MODEL"] = model
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([str(FIRMWARE_DIR / "run.sh"), str(inst), str(rundir), *args], stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, start_new_session=True)
    fw = Firmware(inst, rundir, proc, log_path, extra_parm)
    if model is not None and model.startswith("json"):  # its ports open once the physics answers
        return fw
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if not fw.alive():
            raise RuntimeError(f"firmware instance {inst} exited:\n{fw.tail()}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", fw.port + 3)) == 0:  # probe SERIAL2, keep SERIAL0/1 for the tests
                return fw
        time.sleep(0.2)
    fw.stop()
    raise RuntimeError(f"firmware instance {inst} did not open its ports in 30 s:\n{fw.tail()}")


def heliflight(*args: str, timeout_s: float, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the CLI as a user would (``python -m heliflight ...``), bounded."""
    return subprocess.run([sys.executable, "-m", "heliflight", *args], capture_output=True, text=True,
                          timeout=timeout_s, env={**os.environ, **(env or {})})


def spawn_heliflight(*args: str, log_path: Path) -> subprocess.Popen:
    """Start the CLI in the background, output to ``log_path`` (read it while it runs)."""
    log = open(log_path, "w")
    return subprocess.Popen([sys.executable, "-u", "-m", "heliflight", *args], stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def wait_for_text(path: Path, text: str, timeout_s: float, proc: subprocess.Popen | None = None) -> float:
    """Wait until ``text`` appears in the file; returns the monotonic time it was seen."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return time.monotonic()
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f"'{text}' not seen in {timeout_s:.0f} s:\n{path.read_text(errors='replace')[-3000:]}")
