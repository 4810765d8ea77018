"""``heliflight physics``: our plant of an airframe as the physics of the real ArduPilot firmware.

    HELI_SITL_MODEL=json:127.0.0.1 ../shared/ardupilot-sitl/run.sh 0 run0 &
    heliflight physics --airframe xcell60_wang2019 --ardupilot-json 127.0.0.1:9002
"""
from __future__ import annotations

import signal
import sys
import threading

from heliflight.cli import UserError


def register(sub) -> None:
    p = sub.add_parser("physics", help="an airframe's plant as the physics of the real ArduPilot firmware "
                                       "(its JSON SITL interface, lockstep)")
    p.add_argument("--airframe", required=True, help="profile name or YAML path")
    p.add_argument("--ardupilot-json", default="127.0.0.1:9002", metavar="HOST:PORT",
                   help="UDP address to serve: 127.0.0.1:(9002 + 10 x the firmware's instance), default 127.0.0.1:9002")
    p.add_argument("--scenario", default="none",
                   help="none (default: the airframe as its profile says) or a paper scenario of heliflight.scenarios "
                        "(its parameter error and disturbances, on physics time from the firmware's boot)")
    p.add_argument("--wind-m-s", type=float, default=0.0, metavar="V", help="mean horizontal wind (m/s)")
    p.add_argument("--wind-from-deg", type=float, default=0.0, metavar="D", help="wind from (deg, 0 = north)")
    p.add_argument("--gust-fraction", type=float, default=0.2, metavar="F",
                   help="gust standard deviation per axis over the wind speed (default 0.2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate-hz", type=float, default=400.0, help="physics steps per second of physics time (default 400)")
    p.add_argument("--speedup", type=float, default=None,
                   help="pace to this many times real time (default: as fast as the firmware answers)")
    p.add_argument("--check-params", default="auto", metavar="CONN|auto|off",
                   help="read the firmware's mixing parameters over MAVLink and refuse a profile that disagrees "
                        "(auto: tcp:127.0.0.1:(5763 + 10 x instance), the firmware's SERIAL2)")
    p.add_argument("--frame-timeout-s", type=float, default=5.0, help="end when no frame came for this long (default 5)")
    p.add_argument("--first-frame-timeout-s", type=float, default=60.0,
                   help="end when the firmware sent no first frame in this long (default 60)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="end after this much physics time")
    p.set_defaults(func=run)


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if host not in ("127.0.0.1", "localhost") or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--ardupilot-json {text!r}: expected 127.0.0.1:PORT (the physics binds to loopback only)")
    return "127.0.0.1", int(port)


def check_inputs(args) -> None:
    import math

    from sitl.wind import MAX_WIND_M_S

    for flag, v, lo, hi in (("--wind-m-s", args.wind_m_s, 0.0, MAX_WIND_M_S), ("--gust-fraction", args.gust_fraction, 0.0, 2.0),
                            ("--rate-hz", args.rate_hz, 50.0, 2000.0), ("--frame-timeout-s", args.frame_timeout_s, 0.5, 600.0),
                            ("--first-frame-timeout-s", args.first_frame_timeout_s, 0.5, 3600.0)):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise UserError(f"{flag} {v}: allowed {lo:g}..{hi:g}")
    if args.speedup is not None and not (math.isfinite(args.speedup) and args.speedup > 0):
        raise UserError(f"--speedup {args.speedup}: must be > 0")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration {args.duration}: must be > 0 s")


def run(args) -> int:
    from heliflight.profile import load_profile
    from sitl.ardupilot_json.firmware_check import check_firmware_params, param_link_of
    from sitl.ardupilot_json.server import PhysicsServer
    from sitl.ardupilot_json.vehicle import JsonVehicle, VehicleConfig

    check_inputs(args)
    host, port = _address(args.ardupilot_json)
    profile = load_profile(args.airframe)
    try:
        vehicle = JsonVehicle(profile, VehicleConfig(scenario=args.scenario, wind_m_s=args.wind_m_s,
                                                     wind_from_deg=args.wind_from_deg, gust_fraction=args.gust_fraction,
                                                     seed=args.seed, dt_s=1.0 / args.rate_hz))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        server = PhysicsServer(vehicle, host, port, args.speedup)
    except OSError as exc:
        raise UserError(f"--ardupilot-json {args.ardupilot_json}: cannot bind: {exc.strerror}") from None
    print(f"heliflight physics: {profile.name} ({profile.model}) on udp:{host}:{port}, "
          f"{args.rate_hz:g} Hz, scenario {args.scenario}, wind {args.wind_m_s:g} m/s from {args.wind_from_deg:g} deg",
          flush=True)
    problems: list[str] = []
    conn = param_link_of(args.check_params, port)
    if conn is not None:
        def check() -> None:
            found = check_firmware_params(profile, conn, print)
            if found:
                problems.extend(found)
                server.stop_reason = "profile and firmware disagree"
        threading.Thread(target=check, name="param-check", daemon=True).start()
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        signal.signal(sig, lambda s, f: setattr(server, "stop_reason", f"stopped by {signal.Signals(s).name}"))
    try:
        res = server.serve(args.first_frame_timeout_s, args.frame_timeout_s, until_s=args.duration)
    except FloatingPointError as exc:
        print(f"heliflight physics: {exc}; ending", file=sys.stderr)
        return 1
    finally:
        server.close()
    if problems:
        print(f"heliflight physics: error: {profile.source_path} does not match the firmware's mixing: "
              + "; ".join(problems) + f" (load `heliflight setup --profile {profile.name} --write-parm F.parm` "
              "into the firmware)", file=sys.stderr)
        return 2
    print(f"heliflight physics: {res.reason}; {res.frames} frames, {res.restarts} firmware restarts", flush=True)
    return 0 if res.frames > 0 else 1
