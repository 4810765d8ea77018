"""MAVProxy (pip package ``MAVProxy``, a test extra) as a child process, for tests: commands on
stdin, its output collected by a thread."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
requires_mavproxy = pytest.mark.skipif(not Path(MAVPROXY).exists(),
                                       reason="mavproxy.py not found: install the test extra (pip install 'heliflight[test]')")
MODULES = "link,signing,wp,fence,param,arm,mode,cmdlong,misc,rc"


class MavProxy:
    """mavproxy.py as a child process: commands on stdin, output collected by a thread."""

    def __init__(self, port: int, cwd: Path, streamrate: int = 10, out: str | None = None):
        self.p = subprocess.Popen([sys.executable, MAVPROXY, f"--master=tcp:127.0.0.1:{port}",
                                   f"--default-modules={MODULES}", f"--streamrate={streamrate}"]
                                  + ([f"--out={out}"] if out else []),
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, cwd=cwd)
        self.out = ""
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            with self._lock:
                self.out += line

    def send(self, cmd: str) -> None:
        self.p.stdin.write(cmd + "\n")
        self.p.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 10.0, since: int = 0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                m = re.search(pattern, self.out[since:])
            if m:
                return m
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy: no '{pattern}' within {timeout_s} s; output:\n{self.out[-3000:]}")

    def mark(self) -> int:
        with self._lock:
            return len(self.out)

    def close(self) -> None:
        if self.p.poll() is None:
            try:
                self.send("exit")
                self.p.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.p.kill()
                self.p.wait(timeout=5)
