"""``heliflight sitl``: the built-in simulated autopilot speaking MAVLink on loopback.

    heliflight sitl --airframe xcell60_wang2019 --flavour ardupilot \
        --listen tcp:127.0.0.1:5760 --out udp:127.0.0.1:14550 [--serial-pty] [--lockstep]
"""
from __future__ import annotations

import math
import signal
import sys

from heliflight.cli import UserError
from heliflight.commands import signing_key_flag


def register(sub) -> None:
    p = sub.add_parser("sitl", help="simulated ArduPilot/PX4 helicopter autopilot over MAVLink (SITL)")
    p.add_argument("--airframe", default="xcell60_wang2019", help="profile name or YAML path")
    p.add_argument("--flavour", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--listen", action="append", metavar="tcp:HOST:PORT",
                   help="TCP server (or udp:HOST:PORT to listen); default tcp:127.0.0.1:5760; repeatable")
    p.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                   help="UDP output to a ground station, e.g. udp:127.0.0.1:14550; repeatable")
    p.add_argument("--serial-pty", action="store_true", help="also serve a pseudo-terminal; prints its path")
    p.add_argument("--lockstep", action="store_true", help="advance time one step per received setpoint")
    p.add_argument("--lockstep-dt", type=float, default=0.01, metavar="S", help="lockstep step (s), default 0.01")
    p.add_argument("--speedup", type=float, default=1.0, help="wall-clock pacing factor (1 = real time)")
    p.add_argument("--pacing", choices=("sleep", "spin"), default="sleep",
                   help="free run: sleep between steps (default), or spin: poll, compute each step ahead and send "
                        "its telemetry on time (a core of CPU; stands in for an autopilot on its own computer "
                        "in loop benchmarks)")
    p.add_argument("--scenario", default="hover", help="disturbance/uncertainty scenario (heliflight.scenarios)")
    p.add_argument("--noise", choices=("default", "none", "gnss"), default="default",
                   help="estimator noise: default RTK-class 0.02 m, gnss 0.5 m, none")
    p.add_argument("--latency-ms", type=float, default=None, help="telemetry latency (ms), profile default")
    p.add_argument("--wind", type=float, nargs=2, metavar=("NORTH", "EAST"), default=None,
                   help="steady wind (m/s, blowing towards)")
    p.add_argument("--gusts", type=float, default=None, metavar="STD", help="gust standard deviation (m/s)")
    p.add_argument("--home", type=float, nargs=3, metavar=("LAT", "LON", "ALT"), default=None,
                   help="home position (deg, deg, m AMSL)")
    p.add_argument("--start", choices=("ground", "air"), default="ground",
                   help="start disarmed on the ground, or armed and holding in the air")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--ekf-warmup-s", type=float, default=2.0, metavar="S",
                   help="ArduPilot: seconds from boot to a position estimate (firmware ~42), default 2")
    p.add_argument("--factory-params", action="store_true",
                   help="ArduPilot: firmware defaults (GUID_OPTIONS 0, SCR_ENABLE 0, no script) instead of a "
                        "vehicle set up for heliflight")
    p.add_argument("--fs-dir", default=None, metavar="DIR",
                   help="ArduPilot: the vehicle's files (MAVLink FTP, scripts/) in DIR instead of memory")
    p.add_argument("--rate-loop", choices=("firmware", "fast"), default="firmware",
                   help="ArduPilot GUIDED body-rate response: the real firmware's (delay + ringing, default) or "
                        "the SITL's fast inner loop")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing on every link: sign all sent, ignore unsigned or wrongly signed "
                        "messages (64 hex digits; 'heliflight keygen FILE' makes one)")
    p.set_defaults(func=run)


def build(args):
    from heliflight.scenarios import SCENARIOS
    from sitl.engine import DEFAULT_HOME
    from sitl.links import EndpointError
    from sitl.simulator import Simulator

    if args.scenario not in SCENARIOS:
        raise UserError(f"unknown scenario '{args.scenario}'; available: {sorted(SCENARIOS)}")
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise UserError(f"--speedup must be a positive number, got {args.speedup}")
    if args.latency_ms is not None and not 0 <= args.latency_ms <= 1000:
        raise UserError(f"--latency-ms must be in 0..1000, got {args.latency_ms}")
    if not (math.isfinite(args.ekf_warmup_s) and 0 <= args.ekf_warmup_s <= 600):
        raise UserError(f"--ekf-warmup-s must be in 0..600 s, got {args.ekf_warmup_s}")
    if args.fs_dir is not None:
        import os

        if os.path.exists(args.fs_dir) and not os.path.isdir(args.fs_dir):
            raise UserError(f"--fs-dir {args.fs_dir}: not a directory")
    if args.pacing == "spin" and args.lockstep:
        raise UserError("--pacing spin paces the wall clock: it does not go with --lockstep")
    check_inputs(args)
    key = signing_key_flag(args.signing_key)
    try:
        return Simulator(
            args.airframe, flavour=args.flavour, listen=args.listen or ["tcp:127.0.0.1:5760"], out=args.out,
            serial_pty=args.serial_pty, lockstep=args.lockstep, lockstep_dt_s=args.lockstep_dt,
            speedup=args.speedup, pacing=args.pacing, scenario=args.scenario, noise=args.noise,
            latency_s=None if args.latency_ms is None else args.latency_ms / 1000.0, seed=args.seed,
            home=tuple(args.home) if args.home else DEFAULT_HOME, start=args.start,
            wind_ned_m_s=(args.wind[0], args.wind[1], 0.0) if args.wind else None, gust_std_m_s=args.gusts,
            ekf_warmup_s=args.ekf_warmup_s, factory_params=args.factory_params, fs_dir=args.fs_dir,
            rate_loop=args.rate_loop, signing_key=key)
    except EndpointError as exc:
        raise UserError(str(exc)) from None
    except ValueError as exc:
        raise UserError(str(exc)) from None


def check_inputs(args) -> None:
    """Every number the SITL takes from the command line, checked before anything starts."""
    from heliflight.cli import UserError

    if args.home is not None:
        lat, lon, alt = args.home
        if not -90.0 <= lat <= 90.0:
            raise UserError(f"--home: latitude must be in -90..90 deg, got {lat:g}")
        if not -180.0 <= lon <= 180.0:
            raise UserError(f"--home: longitude must be in -180..180 deg, got {lon:g}")
        if not -500.0 <= alt <= 9000.0:
            raise UserError(f"--home: altitude must be in -500..9000 m AMSL, got {alt:g}")
    if args.wind is not None and not all(abs(v) <= 50.0 for v in args.wind):
        raise UserError(f"--wind: each component must be a number in -50..50 m/s, got {args.wind[0]:g} {args.wind[1]:g}")
    if args.gusts is not None and not 0.0 <= args.gusts <= 20.0:
        raise UserError(f"--gusts must be in 0..20 m/s, got {args.gusts:g}")
    if not 0.0 < args.lockstep_dt <= 1.0:
        raise UserError(f"--lockstep-dt must be in (0, 1] s, got {args.lockstep_dt:g}")
    if args.seed < 0:
        raise UserError(f"--seed must be 0 or more, got {args.seed}")


def run(args) -> int:
    sim = build(args)
    lines = [f"heliflight sitl: {sim.profile.name}, flavour {args.flavour}, "
             + ("lockstep" if args.lockstep else f"speedup {args.speedup:g}")]
    if sim.tcp_port:
        host = (args.listen or ["tcp:127.0.0.1:5760"])[0].split(":")[1]
        lines.append(f"  TCP server: tcp:{host}:{sim.tcp_port}  (mavproxy.py --master tcp:{host}:{sim.tcp_port})")
    for port in sim.udp_ports:
        lines.append(f"  UDP listening on port {port}")
    for out in args.out:
        lines.append(f"  UDP out: {out}")
    if sim.pty_path:
        lines.append(f"  serial pty: {sim.pty_path}")
    if args.signing_key:
        lines.append(f"  MAVLink 2 signing: key {args.signing_key}; unsigned messages are ignored")
    print("\n".join(lines), flush=True)
    signal.signal(signal.SIGTERM, lambda *_: setattr(sim.server, "running", False))
    try:
        sim.run_forever()
    except KeyboardInterrupt:
        print("heliflight sitl: stopped", file=sys.stderr)
    finally:
        sim.stop()
    return 0
