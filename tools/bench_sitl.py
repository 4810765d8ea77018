"""Benchmarks of the built-in SITL over real loopback sockets (medians and p99, never asserted).

    PYTHONPATH=. python tools/bench_sitl.py lockstep [--steps 2000]
    PYTHONPATH=. python tools/bench_sitl.py freerun [--seconds 3]
    PYTHONPATH=. python tools/bench_sitl.py figure8 [--feedforward] [--scenario wang2019]

``lockstep``: wall time of one setpoint -> step-complete round trip (TCP, pymavlink client).
``freerun``: the highest speedup the server sustains (speedup 1000, simulated s per wall s).
``figure8``: the SITL autopilot's own position controller (the baseline the bridge must beat)
flying seed 000's climbing figure eight from SET_POSITION_TARGET_LOCAL_NED; RMS tracking error.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from sitl_client import Lockstep, M, connect, rates_setpoint  # noqa: E402

from heliflight.trajectory import ClimbingFigureEight  # noqa: E402
from sitl.simulator import Simulator  # noqa: E402


def bench_lockstep(steps: int) -> dict:
    with Simulator(lockstep=True, noise="default", start="air") as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        lock = Lockstep(m)
        lock.step(lambda: rates_setpoint(m))
        dts = []
        for _ in range(steps):
            t0 = time.perf_counter()
            lock.step(lambda: rates_setpoint(m))
            dts.append(time.perf_counter() - t0)
    d = np.array(dts) * 1e3
    return {"steps": steps, "median_ms": float(np.median(d)), "p99_ms": float(np.percentile(d, 99)),
            "sim_speed_x": 0.01 / (float(np.mean(d)) * 1e-3)}


def bench_freerun(seconds: float) -> dict:
    with Simulator(speedup=1000.0, noise="default", start="air") as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        t0, s0 = time.monotonic(), sim.time_s
        while time.monotonic() - t0 < seconds:
            m.recv_match(blocking=True, timeout=0.1)
        speed = (sim.time_s - s0) / (time.monotonic() - t0)
    return {"max_speedup_x": speed}


def bench_figure8(scenario: str, feedforward: bool, flavour: str) -> dict:
    traj = ClimbingFigureEight()
    mask = 0b110000000000 if feedforward else 0b110111111000  # yaw + pos (+ vel, acc)
    with Simulator(flavour=flavour, lockstep=True, noise="default", start="air", scenario=scenario) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        lock = Lockstep(m)
        t_ref = [0.0]

        def send():
            ref = traj(t_ref[0])
            p, v, a = ref.pos_ned_m[0], ref.pos_ned_m[1], ref.pos_ned_m[2]
            m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, *p, *v, *a, 0.0, 0.0)

        lock.step(send)
        errs = []
        n = int(round(traj.duration_s / 0.01))
        for k in range(n):
            t_ref[0] = (k + 1) * 0.01
            lock.step(send)
            truth = sim.true_state() if k % 10 == 0 else None
            if truth is not None:
                errs.append(np.linalg.norm(truth[:3] - traj(t_ref[0] - 0.01).pos_ned_m[0]))
    e = np.array(errs)
    return {"scenario": scenario, "flavour": flavour, "feedforward": feedforward,
            "rms_m": float(math.sqrt(np.mean(e**2))), "max_m": float(e.max()), "samples": len(e)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("lockstep", "freerun", "figure8"))
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--scenario", default="wang2019")
    ap.add_argument("--flavour", default="ardupilot", choices=("ardupilot", "px4"))
    ap.add_argument("--feedforward", action="store_true", help="send velocity and acceleration too")
    a = ap.parse_args(argv)
    if a.what == "lockstep":
        out = bench_lockstep(a.steps)
    elif a.what == "freerun":
        out = bench_freerun(a.seconds)
    else:
        out = bench_figure8(a.scenario, a.feedforward, a.flavour)
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in out.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
