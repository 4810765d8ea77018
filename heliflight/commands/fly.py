"""``heliflight fly``: connect to an autopilot, fly a mission with a law, hand back safely."""
from __future__ import annotations

import json
import math
import os
import sys

from heliflight.commands import signing_key_flag


def register(sub) -> None:
    p = sub.add_parser("fly", help="fly a mission on a real autopilot (or the SITL) over MAVLink")
    p.add_argument("--profile", required=True, help="airframe profile YAML (or a name in hardware_profiles/)")
    p.add_argument("--connect", required=True,
                   help="udpin:0.0.0.0:14550 | udpout:HOST:PORT | tcp:HOST:PORT | serial device (/dev/ttyACM0)")
    p.add_argument("--baud", type=int, default=921600, help="serial baud rate (default 921600)")
    p.add_argument("--mission", default="figure8", help="hover | figure8 | circle | identify[:roll,pitch,yaw,heave] | waypoint file (.yaml/.csv)")
    p.add_argument("--duration", type=float, default=None, help="mission duration in s (default: the mission's)")
    p.add_argument("--output", choices=("rates", "actuators", "position"), default="rates",
                   help="rates: SET_ATTITUDE_TARGET; actuators: servo level; position: autopilot's own controller")
    p.add_argument("--rate", type=float, default=100.0, help="control loop rate in Hz (up to 400)")
    p.add_argument("--controller", default=None,
                   help="control law (default: the profile's default_controller, else bbs-gpio)")
    p.add_argument("--record", default=None, help="write the flight record to this file")
    p.add_argument("--tlog", default=None, help="write the autopilot's messages as received to this .tlog "
                                                "(MAVProxy's format: replayable, heliflight analyze reads it)")
    p.add_argument("--arm", action="store_true", help="arm the vehicle if it is not armed")
    p.add_argument("--takeoff-alt", type=float, default=None, help="take off to this height (m) first")
    p.add_argument("--fallback", choices=("auto", "LOITER", "HOLD", "LAND"), default="auto",
                   help="mode requested on failsafe and at mission end. auto (default): ArduPilot LOITER when a "
                        "pilot's RC is live with the collective centred, else LAND; PX4 HOLD (AUTO.LOITER)")
    p.add_argument("--virtual-rc", action="store_true",
                   help="no transmitter (SITL, bench): the bridge plays the pilot over RC_CHANNELS_OVERRIDE (motor "
                        "interlock, sticks centred) and stays the pilot until the vehicle is disarmed; only on an autopilot "
                        "that says it is a simulator (ArduPilot's SIM_SPEEDUP)")
    p.add_argument("--confirm-virtual-rc", action="store_true",
                   help="allow --virtual-rc on a real aircraft (there really is no transmitter: a bench, rotor off)")
    p.add_argument("--estimate-timeout", type=float, default=120.0,
                   help="seconds to wait for a usable position estimate: EKF, GPS fix, home (default 120)")
    p.add_argument("--pilot-timeout", type=float, default=60.0,
                   help="seconds to wait for the pilot to move the motor interlock switch (default 60)")
    p.add_argument("--telemetry-timeout-ms", type=float, default=100.0, help="telemetry staleness limit (ms)")
    p.add_argument("--yaw", choices=("auto", "current", "mission"), default="auto",
                   help="yaw reference: current heading or the mission's own (auto: mission for figure8)")
    p.add_argument("--slew-full-travel-s", type=float, default=0.2,
                   help="actuator slew limit: full travel in this many seconds (match the servos; default 0.2)")
    p.add_argument("--input-delay-ms", type=float, default=0.0,
                   help="known delay from a command to its effect in the telemetry (telemetry latency + servo "
                        "delay and lag, ms): the observers pair each measurement with the input acting then")
    p.add_argument("--loop-poll-us", type=float, default=0.0, metavar="US",
                   help="poll instead of sleeping from this long before the sample due next (us; default 0): "
                        "a CPU woken from idle starts the cycle late; costs that much CPU per period")
    p.add_argument("--realtime-priority", type=int, default=None, metavar="N",
                   help="run the bridge under SCHED_FIFO at priority N (1-99; Linux, needs root or "
                        "CAP_SYS_NICE / an rtprio limit), so other processes cannot delay a cycle")
    p.add_argument("--lockstep", action="store_true", help="drive the loop by the SITL's lockstep telemetry")
    p.add_argument("--json", default=None, help="write loop statistics and the outcome as JSON")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing: sign everything with this key (64 hex digits, "
                        "'heliflight keygen FILE') and accept only messages signed with it")
    p.set_defaults(func=run)


CONNECT_SCHEMES = ("tcp", "tcpin", "udp", "udpin", "udpout", "udpbcast")


def check_connect(text: str) -> str | None:
    """Why ``--connect`` cannot work (None if it may): SCHEME:HOST:PORT or a serial DEVICE[,BAUD]."""
    from heliflight.bridge.link import LinkError, serial_device

    scheme, sep, rest = text.partition(":")
    if not sep or scheme.lower() not in CONNECT_SCHEMES:
        try:
            if serial_device(text) is not None:
                return None  # a serial device (or the SITL's pty)
        except LinkError as exc:
            return str(exc)
        return (f"'{text}' not understood: use {'|'.join(CONNECT_SCHEMES)}:HOST:PORT or a serial device "
                f"DEVICE[,BAUD] (e.g. /dev/ttyAMA0,921600; or --baud)")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        return f"expected {scheme}:HOST:PORT, got '{text}'"
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        return f"port must be a number in 1..65535, got '{port}'"
    return None


def check_inputs(args) -> None:
    """Every number and endpoint of ``fly``, checked before the vehicle is touched."""
    from heliflight.cli import UserError

    why = check_connect(args.connect)
    if why:
        raise UserError(f"--connect: {why}")
    if args.baud <= 0:
        raise UserError(f"--baud must be a positive number, got {args.baud}")
    period_ms = 1000.0 / args.rate
    if not period_ms <= args.telemetry_timeout_ms <= 5000.0:
        raise UserError(f"--telemetry-timeout-ms must be in {period_ms:g}..5000 ms (at least one loop period), "
                        f"got {args.telemetry_timeout_ms:g}")
    if args.duration is not None and not 0.0 < args.duration <= 86400.0:
        raise UserError(f"--duration must be in (0, 86400] s, got {args.duration:g}")
    if not 0.0 < args.slew_full_travel_s <= 10.0:
        raise UserError(f"--slew-full-travel-s must be in (0, 10] s, got {args.slew_full_travel_s:g}")


def run(args) -> int:
    from heliflight.bridge import Bridge, BridgeConfig, BridgeError
    from heliflight.cli import UserError
    from heliflight.control.registry import FACTORIES
    from heliflight.profile import load_profile

    if not 0 < args.rate <= 400:
        raise UserError(f"--rate must be in (0, 400] Hz, got {args.rate:g}")
    if args.controller is not None and args.controller not in FACTORIES:
        raise UserError(f"unknown controller '{args.controller}'; available: {sorted(FACTORIES)}")
    if not 0.0 <= args.loop_poll_us <= 1e6 / args.rate:
        raise UserError(f"--loop-poll-us must be in [0, one period = {1e6 / args.rate:g}] us, got {args.loop_poll_us:g}")
    if args.realtime_priority is not None and not 1 <= args.realtime_priority <= 99:
        raise UserError(f"--realtime-priority must be in [1, 99], got {args.realtime_priority}")
    if not 0.0 <= args.input_delay_ms < 500.0:
        raise UserError(f"--input-delay-ms must be in [0, 500) ms, got {args.input_delay_ms:g}")
    if args.takeoff_alt is not None and not 0.5 <= args.takeoff_alt <= 100:
        raise UserError(f"--takeoff-alt must be in [0.5, 100] m, got {args.takeoff_alt:g}")
    for flag, value, lo, hi in (("--estimate-timeout", args.estimate_timeout, 1.0, 3600.0),
                                ("--pilot-timeout", args.pilot_timeout, 1.0, 3600.0)):
        if not lo <= value <= hi:
            raise UserError(f"{flag} must be in [{lo:g}, {hi:g}] s, got {value:g}")
    if args.confirm_virtual_rc and not args.virtual_rc:
        raise UserError("--confirm-virtual-rc is only meaningful with --virtual-rc")
    for flag, path in (("--record", args.record), ("--json", args.json), ("--tlog", args.tlog)):
        if path:
            _check_writable(flag, path)
    check_inputs(args)
    key = signing_key_flag(args.signing_key)
    profile = load_profile(args.profile)
    if args.controller is None:
        args.controller = profile.default_controller
    if args.controller == "rateloop" and args.output == "rates" and "rateloop" in profile.controllers \
            and profile.gains("rateloop").servo_gain_rad_s_per_rad is not None:
        raise UserError(f"--output rates: {args.profile}'s controllers.rateloop is a servo-level loop "
                        "(servo_gain_rad_s_per_rad, from `identify --output actuators`); fly it with "
                        "--output actuators, or rates output with a rates-identified profile")
    warning = rate_loop_check(profile, args.controller, args.output)  # a refusal raises here
    from heliflight.bridge.missions import MissionError, make_mission

    try:  # validate the mission (file) before touching the vehicle; it is rebuilt at take-over
        make_mission(args.mission, (0.0, 0.0, 0.0), 0.0, args.duration, args.yaw)
    except MissionError as exc:
        raise UserError(str(exc)) from None
    cfg = BridgeConfig(
        connect=args.connect, mission=args.mission, output=args.output, rate_hz=args.rate, controller=args.controller,
        baud=args.baud, record_path=args.record, arm=args.arm, takeoff_alt_m=args.takeoff_alt, lockstep=args.lockstep,
        duration_s=args.duration, yaw=args.yaw, fallback_mode=args.fallback,
        telemetry_timeout_s=args.telemetry_timeout_ms * 1e-3, slew_full_travel_s=args.slew_full_travel_s,
        input_delay_s=args.input_delay_ms * 1e-3, loop_poll_s=args.loop_poll_us * 1e-6, virtual_rc=args.virtual_rc, confirm_virtual_rc=args.confirm_virtual_rc,
        estimate_timeout_s=args.estimate_timeout, pilot_timeout_s=args.pilot_timeout, signing_key=key,
        tlog_path=args.tlog, result_arrays=False,  # nothing here reads them; a long flight's memory stays flat
    )
    if args.realtime_priority is not None:  # before the link opens: refused here, nothing has been touched
        from heliflight.realtime import set_fifo_priority

        try:
            set_fifo_priority(args.realtime_priority)
        except OSError as exc:
            raise UserError(f"--realtime-priority {args.realtime_priority}: the OS refused SCHED_FIFO "
                            f"({exc.strerror or exc}); run as root, or grant CAP_SYS_NICE or an rtprio "
                            "limit (ulimit -r)") from None
    if warning:  # every input is good: one warning line, then the flight
        print(warning, file=sys.stderr)
    from heliflight.bridge.signals import Interrupted, handle_signals

    handle_signals()
    try:
        res = Bridge(profile, cfg).run()
    except BridgeError as exc:
        _write_json(args.json, {"outcome": "refused", "cause": "aborted", "failsafe": str(exc), "exit_code": 2,
                                "loop": None})
        raise UserError(str(exc)) from None
    except (Interrupted, KeyboardInterrupt) as exc:
        name, code = (exc.name, exc.exit_code) if isinstance(exc, Interrupted) else ("SIGINT", 130)
        _write_json(args.json, {"outcome": "interrupted", "cause": "signal", "signal": name,
                                "failsafe": f"interrupted by {name}: handed back", "exit_code": code, "loop": None})
        if not isinstance(exc, Interrupted):
            raise
        print(f"heliflight fly: {exc.name}: handed back (see the log above and the record)", file=sys.stderr)
        return exc.exit_code
    print(f"outcome: {res.action}" + (f" ({res.failsafe})" if res.failsafe else "")
          + (f"; fallback {res.fallback_mode} {'confirmed' if res.fallback_confirmed else 'NOT confirmed'}"
             if res.fallback_mode else ""))
    loop = res.loop
    if loop:
        print(f"loop: {loop['achieved_rate_hz']:.1f} Hz, period p50 {loop['period_p50_ms']:.2f} ms p99 "
              f"{loop['period_p99_ms']:.2f} ms, overruns {loop['overruns']}, latency p99 {loop['latency_p99_ms']:.2f} ms")
        slow = loop_behind_autopilot(loop)
        if slow:
            print(f"heliflight fly: warning: {slow}", file=sys.stderr)
    _write_json(args.json, {"outcome": res.action, "cause": res.cause.name.lower() if res.cause else None,
                            "failsafe": res.failsafe, "exit_code": 0 if res.completed else 1, "loop": loop})
    return 0 if res.completed else 1


def _write_json(path: str | None, summary: dict) -> None:
    """``--json``: the outcome of every run that got as far as the link, refused and interrupted ones too."""
    if path:
        with open(path, "w") as fh:
            json.dump(summary, fh, indent=2)


def loop_behind_autopilot(loop: dict) -> str | None:
    """Why the law ran slower than asked in the autopilot's own time (None: it did not). On hardware
    that clock is the wall's and the overruns say it; a SITL at SIM_SPEEDUP > 1 needs the bridge's loop
    that many times faster on the wall, and a host that cannot keep it flies the law at a lower rate."""
    rate = loop.get("rate_autopilot_clock_hz", math.nan)
    if not rate < 0.8 * loop["rate_hz"]:
        return None
    return (f"the law ran at {rate:.1f} Hz of the autopilot's clock, not {loop['rate_hz']:g} Hz (the loop kept "
            f"{loop['achieved_rate_hz']:.1f} Hz of the wall's): a SITL sped up beyond what this host keeps "
            "(lower --speedup) or a loop this machine cannot hold (lower --rate)")


def rate_loop_check(profile, controller: str, output: str) -> str | None:
    """Rates output drives the autopilot's closed rate loop: a law's attitude gain must keep its phase
    margin around the identified loop (UserError otherwise, with the largest gain that would); a
    profile with no identified loop gets a warning (returned)."""
    from heliflight.cli import UserError
    from heliflight.control.rateloop import (MIN_PHASE_MARGIN_DEG, _attitude_gains, angle_loop_phase_margin_deg,
                                             max_attitude_gain)

    if output != "rates":
        return None
    if "rateloop" not in profile.controllers:
        return (f"heliflight fly: warning: {profile.source_path} has no identified rate loop (controllers.rateloop): "
                "rates output then assumes the autopilot's rate loop is fast; identify it first "
                "(docs/own_helicopter.md: identify --predict, --mission identify, identify)")
    if controller == "rateloop":
        return None  # the wrapper checks the law it wraps when it is built
    loop = profile.gains("rateloop")
    k = _attitude_gains(profile, controller)
    for i, ax in enumerate(("roll", "pitch")):
        if k is None:
            break
        wn, zeta, delay = float(loop.wn_rad_s[i]), float(loop.zeta[i]), float(loop.delay_s[i])
        pm = angle_loop_phase_margin_deg(k[i], wn, zeta, delay)
        if pm < MIN_PHASE_MARGIN_DEG:
            raise UserError(f"{profile.source_path}: controllers.{controller}.k_r1 {k[i]:g} 1/s leaves {pm:.0f} deg "
                            f"phase margin around the identified {ax} rate loop (wn {wn:g} rad/s, zeta {zeta:g}, "
                            f"delay {delay:g} s), need >= {MIN_PHASE_MARGIN_DEG:g}: fly --controller rateloop, "
                            f"or lower k_r1 to <= {max_attitude_gain(wn, zeta, delay, MIN_PHASE_MARGIN_DEG):.1f}")
    return None


def _check_writable(flag: str, path: str) -> None:
    """Before the vehicle is touched: ``path`` can be written (its folder exists and is writable)."""
    from heliflight.cli import UserError

    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise UserError(f"{flag} {path}: is a directory, need a file path")
    if not os.path.isdir(folder):
        raise UserError(f"{flag} {path}: folder {folder} does not exist")
    if not os.access(path if os.path.exists(path) else folder, os.W_OK):
        raise UserError(f"{flag} {path}: not writable")
