"""The flight record of a bridge process survives kill -9 with at most one flush interval lost."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from heliflight.recorder import read_record

ROOT = Path(__file__).resolve().parent.parent


def rows(path: Path) -> int:
    try:
        return read_record(path).data.shape[0]
    except Exception:  # header not written yet
        return 0


def test_record_survives_kill_9(tmp_path):
    rec = tmp_path / "killed.hfr"
    cmd = [sys.executable, "-m", "heliflight", "demo", "--lockstep", "--duration", "60", "--record", str(rec),
           "--report", ""]
    p = subprocess.Popen(cmd, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)},
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 60
        while rows(rec) < 100 and time.monotonic() < t_end:
            time.sleep(0.1)
        time.sleep(0.7)  # > one flush interval (0.5 s) of flying
        seen = rows(rec)
        assert seen >= 100
        time.sleep(0.7)
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait(timeout=10)
    r = read_record(rec)
    assert not r.complete and r.problem  # no end frame: the reader says so
    assert r.data.shape[0] > seen  # frames of the last 0.7 s before the kill were flushed (interval 0.5 s)
    assert r.meta["source"] == "sitl" and r.fields[0] == "t_s"
