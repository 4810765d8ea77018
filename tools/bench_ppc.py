"""Benchmark of the seed-003 law and of ``heliflight compare``.

    python tools/bench_ppc.py [--repeats 3] [--jobs 2]

Prints the ppc / bbs-gpio update time on the T-REX scenario (median and p99 in microseconds over
the 4000 steps of trex-figure8), the simulation speed (simulated s per wall s, median of the
repeats), and the wall time of a small compare matrix with 1 and ``--jobs`` workers.
Reported, not asserted: these machines are shared and noisy.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from heliflight.compare import build_specs, run_matrix  # noqa: E402
from heliflight.control.registry import make_controller  # noqa: E402
from heliflight.profile import load_profile  # noqa: E402
from heliflight.scenarios import make_scenario  # noqa: E402
from heliflight.sim import estimate_from_state, simulate  # noqa: E402
from sitl.integrate import integrate_zoh  # noqa: E402
from sitl.plants import make_plant  # noqa: E402


def update_times_us(profile, name: str, scenario: str, dt: float = 0.02) -> np.ndarray:
    sc = make_scenario(scenario)
    plant = make_plant(profile, np.random.default_rng(0), sc.perturb_fraction, sc.disturbance)
    ctrl = make_controller(name, profile)
    ctrl.reset()
    xs = plant.initial_state(sc.x0)
    times = []
    for k in range(int(sc.duration_s / dt)):
        t = k * dt
        est, ref = estimate_from_state(t, xs), sc.trajectory(t)
        t0 = time.perf_counter()
        cmd = ctrl.update(est, ref, dt)
        times.append(time.perf_counter() - t0)
        xs = integrate_zoh(plant, t, xs, cmd.u_rad.tolist(), dt, 0.002)
    return np.array(times) * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    prof = load_profile("trex250_ppc")
    print(f"{'law':10s} {'update median [us]':>20s} {'p99 [us]':>10s} {'sim speed [x real time]':>25s}")
    for law in ("ppc", "bbs-gpio"):
        us = update_times_us(prof, law, "trex-figure8")
        speeds = []
        for _ in range(args.repeats):
            res = simulate(prof, law, make_scenario("trex-figure8"))
            speeds.append(res.duration_s / res.wall_time_s)
        print(f"{law:10s} {np.median(us):20.1f} {np.percentile(us, 99):10.1f} {statistics.median(speeds):25.0f}")
    profiles = [(n, str(load_profile(n).source_path)) for n in ("trex250_ppc", "xcell60_wang2019")]
    specs = build_specs(["ppc", "bbs-gpio", "bbs-do"], profiles, {}, 2, 20.0, 0.1)
    for jobs in (1, args.jobs):
        t0 = time.perf_counter()
        run_matrix(specs, jobs=jobs, stream=None)
        print(f"compare {len(specs)} runs x 20 s, jobs={jobs}: {time.perf_counter() - t0:.2f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
