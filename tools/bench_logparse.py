#!/usr/bin/env python3
"""Parsing throughput (messages/s, median of N runs) of heliflight's log readers vs pymavlink's
mavlogdump on the same .tlog and .bin, side by side.

Every candidate runs as a fresh subprocess (same interpreter, wall clock, start-up included), so
the comparison is like for like; heliflight's reader is also timed in-process (start-up and
imports excluded). mavlogdump is run twice: ``-q`` (parse only) and with its default text output
to /dev/null (what a user piping it gets).

    PYTHONPATH=. python tools/bench_logparse.py [--runs 5] [LOG ...]
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_LOGS = [ROOT / "tests/data/ardupilot_heli_sitl_flight.tlog", ROOT / "tests/data/ardupilot_heli_sitl_flight.bin"]


def _time(cmd: list[str], runs: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True, env=env)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="*", type=Path, default=DEFAULT_LOGS)
    p.add_argument("--runs", type=int, default=5)
    a = p.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from heliflight.analysis.readers import load_log

    mld = shutil.which("mavlogdump.py")
    mld_cmd = [sys.executable, mld] if mld else [sys.executable, "-m", "pymavlink.tools.mavlogdump"]
    py = sys.executable
    rows = []
    for log_path in a.logs:
        path = str(log_path)
        ts = []
        for _ in range(a.runs):
            t0 = time.perf_counter()
            log = load_log(path)
            ts.append(time.perf_counter() - t0)
        n = log.n_messages
        cands = {
            "heliflight load_log (in-process)": statistics.median(ts),
            "heliflight load_log (subprocess)": _time([py, "-c", f"from heliflight.analysis.readers import load_log; load_log({path!r})"], a.runs),
            "heliflight analyze -q (subprocess, +metrics)": _time([py, "-m", "heliflight", "analyze", "-q", path], a.runs),
            "mavlogdump.py -q (subprocess)": _time(mld_cmd + ["-q", path], a.runs),
            "mavlogdump.py > /dev/null (subprocess)": _time(mld_cmd + [path], a.runs),
        }
        for name, t in cands.items():
            rows.append((log_path.name, log.format, n, name, t, n / t))
    head = ("file", "format", "messages", "parser", "median s", "messages/s")
    widths = [max(len(str(r[i]) if i < 4 else f"{r[i]:.3f}") for r in rows + [head]) for i in range(4)] + [9, 11]
    print(" | ".join(h.ljust(w) for h, w in zip(head, widths)))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(" | ".join([str(r[0]).ljust(widths[0]), r[1].ljust(widths[1]), str(r[2]).rjust(widths[2]),
                          r[3].ljust(widths[3]), f"{r[4]:.3f}".rjust(widths[4]), f"{r[5]:,.0f}".rjust(widths[5])]))
    print(f"\n(median of {a.runs} runs; Python {sys.version.split()[0]}, {os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
