"""Benchmark of the core: controller update time and offline simulation speed.

    python tools/bench_core.py [--repeats 5]

Prints, side by side in one run, the BBS+GPIO and BBS+DO update time (median and p99 in
microseconds, over the steps of the paper scenario) and the simulation speed (simulated seconds
per wall second, median of the repeats). Targets (core issue): BBS+GPIO update <= 50 us median,
simulation >= 100x real time. Reported, not asserted: these machines are shared and noisy.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from heliflight.control.registry import make_controller  # noqa: E402
from heliflight.profile import load_profile  # noqa: E402
from heliflight.scenarios import make_scenario  # noqa: E402
from heliflight.sim import estimate_from_state, simulate  # noqa: E402
from sitl.integrate import integrate_zoh  # noqa: E402
from sitl.plants import make_plant  # noqa: E402


def update_times_us(profile, name: str, dt: float = 0.02) -> np.ndarray:
    sc = make_scenario("wang2019")
    plant = make_plant(profile, np.random.default_rng(0), sc.perturb_fraction, sc.disturbance)
    ctrl = make_controller(name, profile)
    ctrl.reset()
    xs = plant.initial_state(sc.x0)
    times = []
    for k in range(int(sc.duration_s / dt)):
        t = k * dt
        est = estimate_from_state(t, xs)
        ref = sc.trajectory(t)
        t0 = time.perf_counter_ns()
        cmd = ctrl.update(est, ref, dt)
        times.append(time.perf_counter_ns() - t0)
        xs = integrate_zoh(plant, t, xs, cmd.u_rad.tolist(), dt, 0.002)
    return np.array(times[10:]) / 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    prof = load_profile("xcell60_wang2019")
    print(f"{'law':10s} {'update p50 [us]':>16s} {'update p99 [us]':>16s} {'sim speed [x real time]':>24s}")
    for name in ("bbs-gpio", "bbs-do"):
        med, p99, speeds = [], [], []
        for _ in range(args.repeats):
            us = update_times_us(prof, name)
            med.append(float(np.median(us)))
            p99.append(float(np.percentile(us, 99)))
            res = simulate(prof, name, make_scenario("wang2019"))
            speeds.append(res.duration_s / res.wall_time_s)
        print(f"{name:10s} {statistics.median(med):16.1f} {statistics.median(p99):16.1f} {statistics.median(speeds):24.0f}")
    print("targets: bbs-gpio update <= 50 us median; simulation >= 100x real time (control dt 0.02 s, plant RK4 2 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
