"""SIGTERM, SIGHUP and SIGINT to a flying ``heliflight fly`` process (against ``heliflight sitl`` in
its own process): each runs the failsafe hand-back (LAND requested and confirmed), the record is
closed with the signal and the hand-back in it, the exit code is 128 + the signal number, and
``--json`` says so."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from heliflight.recorder import read_record
from sitl.simulator import spawn

ROOT = Path(__file__).resolve().parent.parent


def _fly_and_signal(tmp_path: Path, sig: signal.Signals) -> tuple[int, str, object, str]:
    with spawn("--start", "air", "--scenario", "hover", "--noise", "none") as sim:
        rec, log = tmp_path / f"{sig.name}.hfr", tmp_path / f"{sig.name}.log"
        with open(log, "w") as fh:
            p = subprocess.Popen([sys.executable, "-u", "-m", "heliflight", "fly", "--profile", "xcell60_wang2019",
                                  "--connect", f"tcp:127.0.0.1:{sim.tcp_port}", "--mission", "hover", "--duration", "60",
                                  "--output", "position", "--record", str(rec), "--json", str(rec.with_suffix(".json"))],
                                 stdout=fh, stderr=subprocess.STDOUT,
                                 cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, start_new_session=True)
        try:
            deadline = time.monotonic() + 90
            while "confirmed: flying hover" not in log.read_text() and time.monotonic() < deadline and p.poll() is None:
                time.sleep(0.05)
            assert "confirmed: flying hover" in log.read_text(), log.read_text()[-3000:]
            time.sleep(1.0)
            p.send_signal(sig)
            rc = p.wait(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        mode = _mode(sim.tcp_port)
    summary = json.loads(rec.with_suffix(".json").read_text()) if rec.with_suffix(".json").exists() else None
    return rc, log.read_text(), read_record(rec), mode, summary


def _mode(port: int) -> str:
    from pymavlink import mavutil

    from sitl.autopilot import ARDUPILOT_MODES

    m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250, autoreconnect=False)
    try:
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        return {v: k for k, v in ARDUPILOT_MODES.items()}.get(hb.custom_mode, str(hb.custom_mode)) if hb else "?"
    finally:
        m.close()


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("signals")
    with ThreadPoolExecutor(3) as pool:
        futs = {s: pool.submit(_fly_and_signal, tmp, s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
        return {s: f.result(timeout=200) for s, f in futs.items()}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=lambda s: s.name)
def test_a_signal_mid_hover_hands_back_and_closes_the_record(flights, sig):
    rc, text, rec, mode, summary = flights[sig]
    assert rc == 128 + sig, text[-3000:]
    assert "Traceback" not in text
    msgs = [e["message"] for e in rec.events]
    assert any(f"interrupted by {sig.name}" in m for m in msgs), msgs
    assert any("fallback LAND confirmed" in m for m in msgs), msgs
    assert rec.complete and rec.data.shape[0] > 50
    assert mode == "LAND"
    assert summary is not None and summary["outcome"] == "interrupted" and summary["signal"] == sig.name, summary
    assert summary["exit_code"] == rc
    if sig != signal.SIGHUP:  # after SIGHUP the terminal is gone: the output goes to /dev/null
        assert "LAND confirmed" in text
