"""Real time against the SITL (default noise, 20 ms latency): both output modes at 100 and 200 Hz
fly a 20 s figure-eight section without failsafe, and BBS+GPIO beats the SITL autopilot's own
position controller (SET_POSITION_TARGET_LOCAL_NED, same trajectory and disturbances) >= 2x.

Scenario wang2019-early: the paper's disturbances from 8 s so that a short run sees them. Runs
are separate processes (``heliflight demo``, its SITL in a process of its own), one at a time.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from heliflight.recorder import read_record

ROOT = Path(__file__).resolve().parent.parent
DURATION_S = 20.0
WINDOW_S = (10.0, 20.0)  # after the paper's y-velocity jump at 7 s; disturbances from ~7 s


def launch(tmp: Path, output: str, rate: int) -> tuple[subprocess.Popen, Path, Path]:
    js, rec = tmp / f"{output}{rate}.json", tmp / f"{output}{rate}.hfr"
    cmd = [sys.executable, "-m", "heliflight", "demo", "--output", output, "--rate", str(rate), "--duration",
           str(DURATION_S), "--scenario", "wang2019-early", "--json", str(js), "--record", str(rec), "--report", ""]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True), js, rec


def window_rms_m(rec: Path) -> float:
    """3-D RMS position error (true position) over WINDOW_S."""
    r = read_record(rec)
    t = r.column("t_s")
    sel = (t >= WINDOW_S[0]) & (t <= WINDOW_S[1])
    e = np.stack([r.column(f"ref.pos_ned_m.{a}") - r.column(f"truth.pos_ned_m.{a}") for a in "xyz"], axis=1)[sel]
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("realtime")
    out = {}
    def run_batch(batch):
        procs = {key: launch(tmp, *key) for key in batch}
        for key, (p, js, rec) in procs.items():
            log, _ = p.communicate(timeout=120)
            assert js.exists(), log[-2000:]
            out[key] = (json.loads(js.read_text()), rec, p.returncode, log)

    # one at a time: each run is two processes (the SITL in its own), beside the firmware tests' worker;
    # the paper's velocity step at 7 s takes the roll rate close to the envelope's 3 rad/s, and
    # two runs side by side with the firmware's on two cores have tripped it (3.01 rad/s)
    for batch in ([("rates", 100)], [("actuators", 100)], [("position", 100)], [("rates", 200)], [("actuators", 200)]):
        run_batch(batch)
    # a host stall (2 shared cores) can starve a run of telemetry for > 100 ms: the failsafe is then
    # right, but says nothing about the law; such a run is repeated once, alone (staleness itself is
    # tested in test_bridge_failsafe.py)
    # so is a failsafe of a run whose own loop could not keep its period (p99 over twice the period:
    # the other test worker's CPU-bound tests took the cores; measured 30.7 ms at 100 Hz, quiet 11-14 ms)
    def starved(key, m) -> bool:
        fs = m["failsafe"]
        if not fs:
            return False
        return (any(w in fs for w in ("stale", "heartbeat", "stalled"))
                or m["loop"]["period_p99_ms"] > 2.0 * 1e3 / key[1])

    for key in [k for k, v in out.items() if starved(k, v[0])]:
        print(f"repeating {key} after a host stall: {out[key][0]['failsafe']}, period p99 "
              f"{out[key][0]['loop']['period_p99_ms']:.1f} ms")
        run_batch([key])
    return out


@pytest.mark.parametrize("output", ["rates", "actuators"])
@pytest.mark.parametrize("rate", [100, 200])
def test_completes_without_failsafe(runs, output, rate):
    m, rec, rc, log = runs[(output, rate)]
    assert rc == 0 and m["failsafe"] is None, log[-2000:]
    assert m["duration_s"] >= DURATION_S - 0.05 and not m["diverged"]
    assert m["loop"]["rate_hz"] == rate
    assert m["loop"]["period_p50_ms"] == pytest.approx(1e3 / rate, rel=0.05)
    assert max(m["rms_error_m"].values()) < 0.2


@pytest.mark.parametrize("output", ["rates", "actuators"])
def test_composite_law_beats_autopilot_position_controller_2x(runs, output):
    bbs = window_rms_m(runs[(output, 100)][1])
    ap = window_rms_m(runs[("position", 100)][1])
    print(f"RMS 3-D position error {WINDOW_S[0]:g}-{WINDOW_S[1]:g} s: BBS+GPIO ({output}) {bbs:.4f} m, "
          f"autopilot position controller {ap:.4f} m, ratio {ap / bbs:.2f}")
    assert runs[("position", 100)][0]["failsafe"] is None
    assert ap >= 2.0 * bbs
