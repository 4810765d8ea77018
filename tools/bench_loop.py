"""Benchmark of the bridge loop against the built-in SITL over loopback TCP (real time).

For each loop rate (default 100, 200, 400 Hz) the SITL runs in real time, the bridge requests
telemetry at twice the loop rate and flies a hover with BBS+GPIO; reported: achieved loop rate,
period p50/p99, period jitter |T - T_nominal| p50/p99, overruns, and telemetry-to-setpoint latency
p50/p99 (receipt of the newest telemetry sample -> setpoint written to the socket). Numbers, not
asserts: run it on an idle machine.

The SITL runs in its own process (as the real autopilot is another computer), so the bridge has
the interpreter to itself, with its fast rate loop (as ``heliflight demo`` flies rates output): this
measures the loop, not a law against the firmware-like rate loop (docs/identify.md). By default
that process stands in for an autopilot on its own computer: it spins (``--pacing spin``,
sitl/server.py: its telemetry goes out on the clock, not after a Python step of varying cost) on a
CPU of its own, the bridge on the others (``--sitl-cpu``). On one computer a sleeping SITL costs the
bridge's setpoint write the wake-up of its process (measured here: 0.12 ms median on the write);
a serial port or a network card does not. ``--sitl-pacing sleep --sitl-cpu -1`` measures the loop
against the SITL as ``heliflight sitl`` runs by default. ``--sitl-thread`` runs it in the bridge's process instead, as
``heliflight demo`` does: the two then share the GIL (switch interval 0.5 ms), which alone can
delay a cycle by that. ``--scheduler fixed`` swaps the bridge's ``TelemetryDrivenScheduler`` for
the clock-grid ``FixedRateScheduler`` (the loop before the telemetry-driven one), for side-by-side
numbers. ``--realtime-priority N``: the bridge as ``heliflight fly --realtime-priority N`` runs it
(SCHED_FIFO), and the SITL process at the same priority, standing in for an autopilot whose
telemetry no other process on this computer delays. ``--burners N``: N processes spinning on the bridge's
CPUs for the whole run (a loaded companion computer; the SITL keeps its own CPU, as an autopilot).

    PYTHONPATH=. python tools/bench_loop.py [--rates 100 200 400] [--duration 10] [--output rates]
        [--scheduler telemetry|fixed] [--sitl-thread] [--realtime-priority N] [--poll-us US]
        [--sitl-pacing spin|sleep] [--sitl-cpu N] [--burners N] [--json [FILE]]

``--json`` (no FILE or ``-``: stdout, the table then goes to stderr) writes one object per rate
with rate_hz, achieved_rate_hz, period_p50_ms, period_p99_ms, jitter_p50_ms, jitter_p99_ms,
overruns, cycles, latency_p50_ms, latency_p99_ms, cpu_per_cycle_us (the bridge process's CPU time from
its first tick to the hand-back over the cycles: start-up excluded), failsafe, scheduler, sitl,
realtime_priority, poll_us, sitl_pacing, sitl_cpu, burners.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parent.parent
_SITL_MAIN = """
import os, sys, time
if os.environ.get("HELIFLIGHT_BENCH_CPU"):
    os.sched_setaffinity(0, {int(os.environ["HELIFLIGHT_BENCH_CPU"])})
if int(os.environ.get("HELIFLIGHT_BENCH_FIFO", "0")):
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(os.environ["HELIFLIGHT_BENCH_FIFO"])))
from heliflight.profile import load_profile
from sitl.simulator import Simulator
with Simulator(load_profile("xcell60_wang2019"), flavour="ardupilot", listen=("tcp:127.0.0.1:0",), lockstep=False,
               scenario="hover", seed=0, start="air", noise="none", latency_s=0.0, rate_loop="fast",
               pacing=os.environ["HELIFLIGHT_BENCH_PACING"]) as sim:
    sim.set_param("GUID_OPTIONS", 8)
    print(sim.tcp_port, flush=True)
    sys.stdin.read()  # until the benchmark closes our stdin
"""


@contextlib.contextmanager
def burners(n: int):
    """``n`` child processes that spin on the CPU until the block ends (at normal priority, also when
    the bridge runs under SCHED_FIFO: a burner inheriting it would starve the bridge on its CPU)."""
    def normal() -> None:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))

    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"], preexec_fn=normal) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=5)


@contextlib.contextmanager
def sitl_process(fifo_priority: int = 0, pacing: str = "spin", cpu: int | None = None):
    """The built-in SITL in a child process on 127.0.0.1 (SCHED_FIFO if ``fifo_priority``; ``pacing``
    of its free run, sitl/server.py; only on CPU ``cpu`` if given); yields its TCP port."""
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
               HELIFLIGHT_BENCH_FIFO=str(int(fifo_priority)), HELIFLIGHT_BENCH_PACING=pacing,
               HELIFLIGHT_BENCH_CPU="" if cpu is None else str(int(cpu)))
    proc = subprocess.Popen([sys.executable, "-c", _SITL_MAIN], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env, cwd=ROOT)
    try:
        line = proc.stdout.readline()
        if not line.strip().isdigit():
            raise RuntimeError(f"SITL process did not start (got {line!r})")
        yield int(line)
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _fly_external(profile, port: int, output: str, rate_hz: float, duration_s: float, poll_s: float = 0.0):
    from heliflight.bridge import Bridge, BridgeConfig

    cfg = BridgeConfig(connect=f"tcp:127.0.0.1:{port}", mission="hover", output=output, rate_hz=rate_hz,
                       controller="bbs-gpio", arm=True, duration_s=duration_s, source="sitl", loop_poll_s=poll_s)
    return Bridge(profile, cfg, log=lambda s: None).run()


def _fixed_scheduler(rate_hz, sample_time, clock):
    """The bridge's ``TelemetryDrivenScheduler`` replaced by the clock-grid ``FixedRateScheduler`` (``--scheduler fixed``)."""
    from heliflight.bridge.loop import FixedRateScheduler

    return FixedRateScheduler(rate_hz, clock)


def bench(rate_hz: float, duration_s: float, output: str, scheduler: str = "telemetry",
          separate_sitl: bool = True, fifo_priority: int = 0, poll_s: float = 0.0, pacing: str = "spin",
          sitl_cpu: int | None = None) -> dict:
    from heliflight.commands.demo import fly_against_sitl
    from heliflight.profile import load_profile

    profile = load_profile("xcell60_wang2019")
    patch = (mock.patch("heliflight.bridge.flight.TelemetryDrivenScheduler", _fixed_scheduler)
             if scheduler == "fixed" else contextlib.nullcontext())
    with patch:
        if separate_sitl:
            with sitl_process(fifo_priority, pacing, sitl_cpu) as port:
                res = _fly_external(profile, port, output, rate_hz, duration_s, poll_s)
        else:
            res, _ = fly_against_sitl(profile, output=output, rate_hz=rate_hz, duration_s=duration_s,
                                      mission="hover", scenario="hover", noise="none", latency_s=0.0,
                                      log=lambda s: None)
    out = dict(res.loop)
    out["failsafe"] = res.failsafe
    out["scheduler"] = scheduler
    out["sitl"] = "process" if separate_sitl else "thread"
    out["realtime_priority"] = fifo_priority or None
    out["poll_us"] = poll_s * 1e6 if separate_sitl else 0.0
    out["sitl_pacing"] = pacing if separate_sitl else "sleep"
    out["sitl_cpu"] = sitl_cpu if separate_sitl else None
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rates", type=float, nargs="+", default=[100.0, 200.0, 400.0])
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--output", choices=("rates", "actuators"), default="rates")
    p.add_argument("--scheduler", choices=("telemetry", "fixed"), default="telemetry")
    p.add_argument("--sitl-thread", action="store_true",
                   help="run the SITL in the bridge's process (as heliflight demo does), not its own")
    p.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                   help="SCHED_FIFO priority N (1-99) for the bridge and the SITL process (default: none)")
    p.add_argument("--poll-us", type=float, default=0.0, metavar="US",
                   help="the bridge's --loop-poll-us (SITL in its own process; default 0: sleep)")
    p.add_argument("--sitl-pacing", choices=("spin", "sleep"), default="spin",
                   help="the SITL process's free-run pacing: spin (default: polls, sends each step's telemetry on "
                        "time, as an autopilot on its own computer) or sleep (as heliflight sitl by default)")
    p.add_argument("--sitl-cpu", type=int, default=None, metavar="N",
                   help="the SITL process only on CPU N and the bridge on the others (default with spin pacing on "
                        "2+ CPUs: the last CPU; -1: no pinning). Unpinned, the scheduler can wake the bridge on "
                        "the spinning SITL's CPU (a socket's reader on its writer's), behind it")
    p.add_argument("--burners", type=int, default=0, metavar="N",
                   help="N processes spinning on the bridge's CPUs for the whole run (default 0)")
    p.add_argument("--json", nargs="?", const="-", default=None, metavar="FILE")
    a = p.parse_args(argv)
    if a.burners < 0:
        p.error(f"--burners {a.burners}: need 0 or more")
    if a.realtime_priority:
        from heliflight.realtime import set_fifo_priority

        set_fifo_priority(a.realtime_priority)
    cpus = sorted(os.sched_getaffinity(0))
    sitl_cpu = a.sitl_cpu
    if sitl_cpu is None:
        sitl_cpu = cpus[-1] if a.sitl_pacing == "spin" and len(cpus) >= 2 and not a.sitl_thread else -1
    if sitl_cpu >= 0:
        if sitl_cpu not in cpus or len(cpus) < 2:
            p.error(f"--sitl-cpu {sitl_cpu}: need one of the CPUs {cpus} and at least one more for the bridge")
        os.sched_setaffinity(0, set(cpus) - {sitl_cpu})
    with burners(a.burners):
        rows = [bench(r, a.duration, a.output, a.scheduler, not a.sitl_thread, a.realtime_priority, a.poll_us * 1e-6,
                      a.sitl_pacing, None if sitl_cpu < 0 else sitl_cpu) for r in a.rates]
    for r in rows:
        r["burners"] = a.burners
    head = f"{'rate [Hz]':>9} {'achieved':>9} {'T p50 ms':>9} {'T p99 ms':>9} {'jit p50':>8} {'jit p99':>8} " \
           f"{'overruns':>8} {'lat p50':>8} {'lat p99':>8} {'CPU us':>7}  failsafe"
    out = sys.stderr if a.json == "-" else sys.stdout
    print(head, file=out)
    for r in rows:
        print(f"{r['rate_hz']:9.0f} {r['achieved_rate_hz']:9.1f} {r['period_p50_ms']:9.3f} {r['period_p99_ms']:9.3f} "
              f"{r['jitter_p50_ms']:8.3f} {r['jitter_p99_ms']:8.3f} {r['overruns']:8d} {r['latency_p50_ms']:8.3f} "
              f"{r['latency_p99_ms']:8.3f} {r['cpu_per_cycle_us']:7.0f}  {r['failsafe']}", file=out)
    if a.json == "-":
        print(json.dumps(rows, indent=2))
    elif a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
