"""Benchmark of the core: controller update time and offline simulation speed.

    python tools/bench_core.py [--repeats 5] [--laws bbs-gpio,aflc] [--json [FILE]]

Prints, side by side in one run, every law's update time (median and p99 in microseconds, over
the steps of seed 000's scenario on the X-Cell) and the offline simulation speed of that scenario
(control dt 0.02 s, plant RK4 2 ms; simulated seconds per wall second, median of the repeats).
Compiled parts are loaded by one warm-up run first. ``--json FILE`` (``-`` or no FILE: stdout)
writes {"laws": {LAW: {"update_p50_us", "update_p99_us", "sim_speed_x_realtime"}}}.
Targets (speed issue): bbs-gpio <= 20 us median, every other law <= 50 us, simulation >= 300x.
Reported, not asserted: these machines are shared and noisy.
"""
from __future__ import annotations

import argparse
import json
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


LAWS = ("bbs-gpio", "bbs-do", "aflc", "aadrc", "zouhuo", "ppc")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--laws", default=",".join(LAWS), help="comma-separated laws (default: all)")
    ap.add_argument("--json", nargs="?", const="-", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    prof = load_profile("xcell60_wang2019")
    laws = [n.strip() for n in args.laws.split(",") if n.strip()]
    out = {}
    log = sys.stderr if args.json == "-" else sys.stdout
    print(f"{'law':10s} {'update p50 [us]':>16s} {'update p99 [us]':>16s} {'sim speed [x real time]':>24s}", file=log)
    for name in laws:
        simulate(prof, name, make_scenario("wang2019"), duration_s=1.0)  # warm-up: load compiled code
        med, p99, speeds = [], [], []
        for _ in range(args.repeats):
            us = update_times_us(prof, name)
            med.append(float(np.median(us)))
            p99.append(float(np.percentile(us, 99)))
            res = simulate(prof, name, make_scenario("wang2019"))
            speeds.append(res.duration_s / res.wall_time_s)
        row = {"update_p50_us": statistics.median(med), "update_p99_us": statistics.median(p99),
               "sim_speed_x_realtime": statistics.median(speeds)}
        out[name] = row
        print(f"{name:10s} {row['update_p50_us']:16.1f} {row['update_p99_us']:16.1f} {row['sim_speed_x_realtime']:24.0f}",
              file=log)
    print("targets: bbs-gpio update <= 20 us median, other laws <= 50 us; simulation >= 300x real time "
          "(control dt 0.02 s, plant RK4 2 ms)", file=log)
    if args.json is not None:
        text = json.dumps({"laws": out}, indent=2)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
