"""Soak: one long flight of ``heliflight fly`` (a child process, as a user runs it), sampled every
minute: the process's resident memory and CPU time, the record's size, and, from the record, each
minute's cycles, loop period p99, overruns, telemetry-to-setpoint latency p99 and the observers'
largest |d_hat|. "Flat" is judged from minute 2 (minute 1 holds the take-over) to the last:

- RSS grows by at most ``RSS_GROWTH_MB``;
- the record's bytes per minute, median of the last third, within ``RECORD_TOLERANCE`` of minutes 2-4's
  (a minute holds 120 +- 1 of its 0.5 s flushes);
- CPU per cycle and loop p99, median of the last third, within ``TIMING_FACTOR`` of minutes 2-4's;
- every observer state's largest |d_hat| of the last third within ``OBSERVER_FACTOR`` of minutes 2-4's
  (hover: a steady disturbance; figure eights: a periodic one, so every minute sees the same range).

Targets: ``sitl`` flies the X-Cell 60 profile (bbs-gpio, rates output) against our SITL in its own
process (spinning on a CPU of its own, as ``tools/bench_loop.py`` by default: an autopilot on its own
computer), in the air from the start; ``firmware`` flies the firmware helicopter's profile
(its rateloop law) on a cold boot of ArduCopter-heli 4.5.7 SITL after ``setup --apply``, from the
ground (``--arm --takeoff-alt 5 --virtual-rc``). ``--mission figure8`` repeats the figure eight
(72 s period after its 7 s climb) for the whole duration.

    PYTHONPATH=. python tools/soak.py [--target sitl|firmware] [--minutes 30] [--rate 400]
        [--mission hover|figure8] [--json FILE] [--out FILE.md]

The firmware target needs HELIFLIGHT_ARDUPILOT_SITL (default ../shared/ardupilot-sitl).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HELIFLIGHT_ARDUPILOT_SITL", str((ROOT.parent / "shared" / "ardupilot-sitl").resolve()))

RSS_GROWTH_MB = 8.0
RECORD_TOLERANCE = 0.02
TIMING_FACTOR = 1.5
OBSERVER_FACTOR = 1.5
_TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
_D_NAMES = [f"obs.d_hat.d{i}" for i in range(1, 7)]


def proc_sample(pid: int) -> tuple[float, float]:
    """(resident memory MB, CPU seconds user + system) of process ``pid`` from /proc."""
    with open(f"/proc/{pid}/status") as fh:
        rss_kb = next(int(ln.split()[1]) for ln in fh if ln.startswith("VmRSS:"))
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return rss_kb / 1024.0, (int(fields[11]) + int(fields[12])) * _TICK_S  # utime, stime (proc(5) 14, 15)


def sample_until_exit(proc, record: Path, sample_s: float) -> list[dict]:
    """Every ``sample_s`` of wall time from now until ``proc`` exits: t_s, rss_mb, cpu_s, record_bytes."""
    t0, out = time.monotonic(), []
    while proc.poll() is None:
        try:
            rss, cpu = proc_sample(proc.pid)
        except (FileNotFoundError, ProcessLookupError, StopIteration):
            break
        out.append({"t_s": time.monotonic() - t0, "rss_mb": rss, "cpu_s": cpu,
                    "record_bytes": record.stat().st_size if record.exists() else 0})
        deadline = t0 + len(out) * sample_s
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
    return out


def minutes_table(samples: list[dict], rec) -> list[dict]:
    """One row per sampling interval: the samples' differences and the record's rows in it (mission time)."""
    t = rec.column("t_s")
    period, overrun, latency = rec.column("loop.period_s"), rec.column("loop.overrun"), rec.column("loop.latency_s")
    d_hat = np.column_stack([rec.column(n) for n in _D_NAMES])
    rows = []
    for a, b in zip(samples, samples[1:]):
        sel = (t >= a["t_s"]) & (t < b["t_s"])
        n = int(sel.sum())
        dt = b["t_s"] - a["t_s"]
        rate = n / dt if dt > 0 else 0.0
        with np.errstate(all="ignore"):
            rows.append({
                "minute": len(rows) + 1, "cycles": n, "rss_mb": b["rss_mb"],
                "cpu_per_cycle_us": (b["cpu_s"] - a["cpu_s"]) / (rate * dt) * 1e6 if n else float("nan"),
                "record_bytes_per_min": (b["record_bytes"] - a["record_bytes"]) * 60.0 / dt,
                "period_p99_ms": float(np.nanpercentile(period[sel], 99) * 1e3) if n else float("nan"),
                "overruns": int(np.nansum(overrun[sel])) if n else 0,
                "latency_p99_ms": float(np.nanpercentile(latency[sel], 99) * 1e3) if n else float("nan"),
                "d_hat_max_abs": np.nanmax(np.abs(d_hat[sel]), axis=0).tolist() if n else [float("nan")] * 6,
            })
    return rows


def verdict(rows: list[dict]) -> dict[str, tuple[bool, str]]:
    """Each "flat" criterion of the module docstring: (held, the numbers)."""
    body = rows[1:]  # minute 1 holds the take-over
    if len(body) < 3:
        return {"duration": (False, f"{len(rows)} minutes: too short to judge (need 4)")}
    early, late = body[:3], body[-max(1, len(body) // 3):]

    def med(rs, key):
        return float(np.nanmedian([r[key] for r in rs]))

    out = {}
    g = body[-1]["rss_mb"] - body[0]["rss_mb"]
    out["rss"] = (g <= RSS_GROWTH_MB, f"{body[0]['rss_mb']:.1f} -> {body[-1]['rss_mb']:.1f} MB ({g:+.1f}, bound {RSS_GROWTH_MB:g})")
    e, lt = med(early, "record_bytes_per_min"), med(late, "record_bytes_per_min")
    dev = abs(lt / e - 1.0) if e > 0 else float("inf")
    out["record"] = (dev <= RECORD_TOLERANCE, f"{e / 1e6:.3f} -> {lt / 1e6:.3f} MB/min ({dev:.1%}, bound {RECORD_TOLERANCE:.0%})")
    for key, unit in (("cpu_per_cycle_us", "us"), ("period_p99_ms", "ms")):
        e, lt = med(early, key), med(late, key)
        out[key] = (lt <= TIMING_FACTOR * e, f"{e:.3g} -> {lt:.3g} {unit} (bound x{TIMING_FACTOR:g})")
    e = np.nanmedian([r["d_hat_max_abs"] for r in early], axis=0)
    lt = np.nanmedian([r["d_hat_max_abs"] for r in late], axis=0)
    ok = bool(np.all((lt <= OBSERVER_FACTOR * e + 1e-9) | ~np.isfinite(e)))
    out["observers"] = (ok, "max|d_hat| d1..d6 " + " ".join(f"{x:.3g}->{y:.3g}" for x, y in zip(e, lt))
                        + f" (bound x{OBSERVER_FACTOR:g})")
    return out


def _fly_args(profile: str, connect: str, a, record: Path, js: Path) -> list[str]:
    return ["fly", "--profile", profile, "--connect", connect, "--mission", a.mission, "--duration",
            str(a.minutes * 60.0), "--output", "rates", "--rate", str(a.rate), "--arm", "--record", str(record),
            "--json", str(js)]


def soak(a, tmp: Path) -> dict:
    from firmware import heliflight, spawn_heliflight, start_firmware, wait_for_text
    from heliflight.recorder import read_record

    record, js, log = tmp / "soak.hfr", tmp / "soak.json", tmp / "soak.log"
    if a.target == "sitl":
        from bench_loop import sitl_process

        cpus = sorted(os.sched_getaffinity(0))
        sitl_cpu = cpus[-1] if len(cpus) >= 2 else None
        with sitl_process(0, "spin", sitl_cpu) as port:
            if sitl_cpu is not None:
                os.sched_setaffinity(0, set(cpus) - {sitl_cpu})  # the bridge (our child) inherits it
            proc = spawn_heliflight(*_fly_args("xcell60_wang2019", f"tcp:127.0.0.1:{port}", a, record, js),
                                    "--controller", "bbs-gpio", log_path=log)
            os.sched_setaffinity(0, set(cpus))
            wait_for_text(log, "confirmed: flying", 120, proc)
            samples = sample_until_exit(proc, record, a.sample_s)
    else:
        fw = start_firmware(tmp / "fw")
        try:
            profile = str(ROOT / "hardware_profiles" / "ardupilot_sitl_heli.yaml")
            r = heliflight("setup", "--connect", fw.conn(), "--profile", profile, "--output", "rates", "--apply",
                           timeout_s=180)
            if r.returncode != 0:
                raise RuntimeError(f"setup failed: {(r.stdout + r.stderr)[-500:]}")
            proc = spawn_heliflight(*_fly_args(profile, fw.conn(), a, record, js), "--takeoff-alt", "5",
                                    "--virtual-rc", log_path=log)
            wait_for_text(log, "confirmed: flying", 300, proc)
            samples = sample_until_exit(proc, record, a.sample_s)
        finally:
            fw.stop()
    rec = read_record(record)
    rows = minutes_table(samples, rec)
    result = json.loads(js.read_text()) if js.exists() else {}
    return {"target": a.target, "mission": a.mission, "rate_hz": a.rate, "minutes": a.minutes, "exit": proc.returncode,
            "outcome": result.get("outcome"), "record_complete": rec.complete, "rows": rows,
            "verdict": {k: list(v) for k, v in verdict(rows).items()}}


def table(res: dict) -> str:
    out = [f"{res['target']}, {res['mission']}, {res['rate_hz']:g} Hz, {res['minutes']:g} min: exit {res['exit']}, "
           f"outcome {res['outcome']}, record {'closed' if res['record_complete'] else 'NOT closed'}", "",
           "| minute | cycles | RSS MB | CPU us/cycle | record MB/min | period p99 ms | overruns | latency p99 ms | max abs d_hat d1..d6 |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        d = " ".join(f"{x:.2g}" for x in r["d_hat_max_abs"])
        out.append(f"| {r['minute']} | {r['cycles']} | {r['rss_mb']:.1f} | {r['cpu_per_cycle_us']:.0f} | "
                   f"{r['record_bytes_per_min'] / 1e6:.2f} | {r['period_p99_ms']:.2f} | {r['overruns']} | "
                   f"{r['latency_p99_ms']:.2f} | {d} |")
    out.append("")
    out += [f"- {k}: {'flat' if ok else 'NOT flat'}: {why}" for k, (ok, why) in res["verdict"].items()]
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--target", choices=("sitl", "firmware"), default="sitl")
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--rate", type=float, default=None, help="loop rate in Hz (default: sitl 400, firmware 100)")
    p.add_argument("--mission", choices=("hover", "figure8"), default="figure8")
    p.add_argument("--sample-s", type=float, default=60.0, help="sampling interval (default 60 s)")
    p.add_argument("--json", default=None, metavar="FILE")
    p.add_argument("--out", default=None, metavar="FILE.md", help="also write the table here")
    a = p.parse_args(argv)
    if a.rate is None:
        a.rate = 400.0 if a.target == "sitl" else 100.0
    if not (a.minutes > 0 and a.sample_s > 0):
        p.error("--minutes and --sample-s must be positive")
    with tempfile.TemporaryDirectory() as d:
        res = soak(a, Path(d))
    text = table(res)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2))
    flat = all(ok for ok, _ in res["verdict"].values())
    return 0 if flat and res["record_complete"] and res["exit"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
