"""``heliflight demo``: the built-in SITL on loopback + the bridge flying the paper's figure eight.

One command, no hardware: starts the built-in SITL (scenario wang2019: the paper's disturbances and
+-10 % model error) in its own process (``sitl.process``: an autopilot is another computer), connects
the bridge over a real TCP socket, flies the climbing figure eight of seed 000 with BBS+GPIO
(default: actuator output, the full law as in the paper), prints the metrics table, and writes the
flight record, a JSON summary and an HTML/plot report. ``--lockstep``: deterministic, the SITL (in
this process) steps once per setpoint, no sensor noise or latency; otherwise real time with the
default noise and 20 ms latency. JSON keys = ``heliflight sim --json`` keys + ``loop`` + ``failsafe``.
``--offline``: the paper's headline comparison instead (BBS+GPIO and BBS+DO on the offline plant,
``heliflight.sim``), metrics table, ``OUT/metrics.json`` and ``OUT/demo.png``.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("demo", help="fly the paper's figure eight through the bridge against the built-in SITL")
    p.add_argument("--lockstep", action="store_true", help="deterministic lockstep (no noise, no latency)")
    p.add_argument("--json", default=None, help="write the metrics as JSON")
    p.add_argument("--output", choices=("rates", "actuators", "position"), default="actuators",
                   help="actuators (default): the full composite law as in the paper; rates: its virtual rate "
                        "controls through the autopilot's rate loop; position: the autopilot's own controller")
    p.add_argument("--flavour", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--rate", type=float, default=100.0, help="loop rate in Hz")
    p.add_argument("--controller", default="bbs-gpio")
    p.add_argument("--duration", type=float, default=80.0, help="mission duration in s (paper: 80)")
    p.add_argument("--record", default="demo.hfr", help="flight record path (default demo.hfr)")
    p.add_argument("--report", default="demo_report", help="directory for the HTML report and plots")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="wang2019", help="SITL scenario (default wang2019: the paper's disturbances)")
    p.add_argument("--offline", action="store_true",
                   help="no SITL/bridge: BBS+GPIO vs BBS+DO on the offline plant (the paper's comparison)")
    p.add_argument("--out", default="heliflight-demo", help="--offline: folder for the plot and metrics")
    p.set_defaults(func=run)


def flight_metrics(res, controller: str, scenario: str, wall_time_s: float) -> dict:
    """``heliflight sim --json`` metrics of a bridge flight, plus ``loop`` and ``failsafe``."""
    from heliflight.metrics import sim_metrics
    from heliflight.sim import SimResult

    if res.t_s.size == 0:
        raise ValueError("no control cycle was flown")
    sr = SimResult(controller=controller, scenario=scenario, t_s=res.t_s, x=res.x, ref_pos_ned_m=res.ref_pos_ned_m,
                   ref_yaw_rad=res.ref_yaw_rad, u_rad=np.nan_to_num(res.u_rad), u_sat=res.u_sat, d_true=res.d_true,
                   d_hat=res.d_hat, diverged=not res.completed, wall_time_s=wall_time_s)
    m = sim_metrics(sr)
    if np.isnan(res.u_rad[:, 1:]).all():  # rates output: only the collective was ours
        for n in ("lon", "lat", "ped"):
            m["max_abs_input_rad"][n] = math.nan
            m["saturation_time_fraction"][n] = math.nan
        for n in ("d2", "d5", "d6"):  # rotational observers model inputs the autopilot did not apply
            m["rms_disturbance_estimation_error"][n] = math.nan
    loop = res.loop or {}
    m["loop"] = {k: loop.get(k, math.nan) for k in ("rate_hz", "period_p50_ms", "period_p99_ms", "overruns", "latency_p99_ms")}
    m["failsafe"] = res.failsafe
    return m


def input_delay_for(profile, latency_s: float) -> float:
    """Known input-to-measurement delay of a SITL flight: telemetry latency + servo delay + lag."""
    if latency_s <= 0.0:
        return 0.0
    s = profile.sitl
    return latency_s + float(s.get("servo_delay_s", 0.0)) + float(s.get("servo_lag_s", 0.0))


def fly_against_sitl(profile, *, output="rates", flavour="ardupilot", rate_hz=100.0, controller="bbs-gpio",
                     duration_s=80.0, lockstep=False, record_path=None, seed=0, noise=None, latency_s=None,
                     scenario="wang2019", mission="figure8", log=print, sim_kwargs=None, bridge_kwargs=None,
                     on_start=None, process=False):
    """Start the SITL, fly ``mission`` through the bridge, stop the SITL; returns (FlightResult, wall_s).

    The SITL starts in the air (armed, holding the scenario's initial state: the paper's P(0) = 0).
    ``process``: the SITL in its own process (``sitl.process``: the bridge's loop does not share the
    interpreter with it), else a thread of this one. ``on_start(sim)`` runs once an in-process SITL
    is up (tests inject faults from there)."""
    from sitl.process import SimulatorProcess
    from sitl.simulator import Simulator

    if process and on_start is not None:
        raise ValueError("on_start needs the in-process SITL (process=False)")
    kw = dict(flavour=flavour, listen=("tcp:127.0.0.1:0",), lockstep=lockstep, scenario=scenario, seed=seed,
              start="air",
              noise=noise or ("none" if lockstep else "default"),
              latency_s=(0.0 if lockstep else 0.02) if latency_s is None else latency_s)
    if output == "rates":
        # the papers' laws in rates output assume an inner rate loop much faster than their attitude loop;
        # the real ArduPilot's GUIDED rate loop (the SITL's default) is not (docs/sitl.md, docs/identify.md)
        kw["rate_loop"] = "fast"
    kw.update(sim_kwargs or {})
    switch_s = sys.getswitchinterval()
    if not process:  # SITL and bridge share this process: a short GIL switch interval keeps 200-400 Hz loops on time
        sys.setswitchinterval(min(switch_s, 0.0005))
    try:
        with (SimulatorProcess(profile, **kw) if process else Simulator(profile, **kw)) as sim:
            return _fly_one(sim, profile, kw, output, flavour, rate_hz, controller, duration_s, lockstep, record_path,
                            mission, log, bridge_kwargs, on_start, process)
    finally:
        sys.setswitchinterval(switch_s)


def _fly_one(sim, profile, kw, output, flavour, rate_hz, controller, duration_s, lockstep, record_path, mission, log,
             bridge_kwargs, on_start, process):
    import time

    from heliflight.bridge import Bridge, BridgeConfig

    if output == "rates" and flavour == "ardupilot":
        sim.set_param("GUID_OPTIONS", 8)  # direct-thrust collective, as a user sets it for rates output
    if on_start is not None:
        on_start(sim)
    bkw = {"input_delay_s": input_delay_for(profile, kw["latency_s"])}
    bkw.update(bridge_kwargs or {})
    cfg = BridgeConfig(connect=f"tcp:127.0.0.1:{sim.tcp_port}", mission=mission, output=output, rate_hz=rate_hz,
                       controller=controller, record_path=record_path, arm=True, lockstep=lockstep,
                       duration_s=duration_s, source="sitl", **bkw)
    if process:  # published by the SITL process after each step
        truth = sim.truth
    elif lockstep:  # the SITL waits for our setpoint: ask its thread (exact)
        def truth():
            return sim.true_state(), sim.true_disturbances()
    else:  # real time: read the engine's latest state directly, no round trip through its thread
        def truth():
            e = sim.engine
            return np.array(e.rigid()), np.asarray(e.true_disturbances())
    bridge = Bridge(profile, cfg, log=log, truth=truth)
    t0 = time.perf_counter()
    res = bridge.run()
    return res, time.perf_counter() - t0


def _json_safe(obj):
    """NaN/inf -> null (strict JSON), numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def run_offline(args) -> int:
    """The paper's headline comparison on the offline plant (both composite laws)."""
    from heliflight.metrics import format_table, sim_metrics
    from heliflight.plots import plot_results
    from heliflight.profile import load_profile
    from heliflight.scenarios import make_scenario
    from heliflight.sim import simulate

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prof = load_profile("xcell60_wang2019")
    results = [simulate(prof, c, make_scenario("wang2019"), seed=args.seed) for c in ("bbs-gpio", "bbs-do")]
    rows = [sim_metrics(r) for r in results]
    print("seed 000 scenario: climbing figure eight, +-10 % parameters, six disturbances from 20 s")
    print(format_table(rows))
    js = Path(args.json) if args.json else out / "metrics.json"
    js.write_text(json.dumps(rows, indent=2))
    png = plot_results(results, out / "demo.png")
    print(f"metrics: {js}\nplot:    {png}")
    return 1 if any(r["diverged"] for r in rows) else 0


def run(args) -> int:
    if args.offline:
        return run_offline(args)
    from heliflight.bridge import BridgeError
    from heliflight.cli import UserError
    from heliflight.metrics import format_table
    from heliflight.profile import load_profile

    profile = load_profile("xcell60_wang2019")
    try:
        res, wall = fly_against_sitl(profile, output=args.output, flavour=args.flavour, rate_hz=args.rate,
                                     controller=args.controller, duration_s=args.duration, lockstep=args.lockstep,
                                     record_path=args.record or None, seed=args.seed, scenario=args.scenario,
                                     process=not args.lockstep)
    except BridgeError as exc:
        raise UserError(str(exc)) from None
    name = args.controller if args.output != "position" else "autopilot-pos"
    m = flight_metrics(res, name, args.scenario, wall)
    print(format_table([m]))
    lp = m["loop"]
    print(f"loop {lp['rate_hz']:g} Hz: period p50 {lp['period_p50_ms']:.2f} ms, p99 {lp['period_p99_ms']:.2f} ms, "
          f"overruns {lp['overruns']}, latency p99 {lp['latency_p99_ms']:.2f} ms; failsafe: {m['failsafe']}")
    if args.json:
        Path(args.json).write_text(json.dumps(_json_safe(m), indent=2, allow_nan=False))
    if args.record and args.report:
        try:
            from heliflight.analysis.cli import run as analyze

            out = Path(args.report)
            out.mkdir(parents=True, exist_ok=True)
            analyze([args.record], html=str(out / "report.html"), plots=str(out), quiet=True)
            print(f"wrote: {args.record}, {out / 'report.html'}" + (f", {args.json}" if args.json else ""))
        except ImportError as exc:  # plotting extra not installed
            print(f"report skipped ({exc}); record written to {args.record}", file=sys.stderr)
    return 0 if res.completed else 1
