"""``heliflight setup``: check (and with --apply, make) an autopilot ready for offboard flight."""
from __future__ import annotations

import sys

from heliflight.commands import signing_key_flag


def register(sub) -> None:
    p = sub.add_parser("setup", help="show and apply the autopilot parameters (and ArduPilot Lua script) "
                                     "that offboard flight with an output needs")
    p.add_argument("--connect", default=None,
                   help="udpin:0.0.0.0:14550 | udpout:HOST:PORT | tcp:HOST:PORT | serial device (/dev/ttyACM0); "
                        "optional with --write-parm")
    p.add_argument("--profile", required=True, help="airframe profile YAML (or a name in hardware_profiles/)")
    p.add_argument("--output", choices=("rates", "actuators", "position"), default="rates",
                   help="the output `heliflight fly` will use (default rates)")
    p.add_argument("--baud", type=int, default=921600, help="serial baud rate (default 921600)")
    p.add_argument("--apply", action="store_true",
                   help="write the parameters, upload the script, reboot if needed, and check again")
    p.add_argument("--yes", action="store_true", help="with --apply: do not ask for confirmation in a terminal")
    p.add_argument("--write-parm", default=None, metavar="FILE",
                   help="write the profile's ArduPilot TradHeli parameters (each with its rule) to FILE; "
                        "with --connect, then check the autopilot as usual")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="also send SETUP_SIGNING with this key (64 hex digits, 'heliflight keygen FILE'): from then on "
                        "the autopilot accepts only signed messages (use a trusted link: USB or SERIAL0)")
    p.set_defaults(func=run)


def run(args) -> int:
    from heliflight.bridge import setup as S
    from heliflight.bridge.ardupilot_parm import parameters
    from heliflight.bridge.link import Link, LinkError
    from heliflight.cli import UserError
    from heliflight.profile import ProfileError, load_profile

    if args.connect is None and args.write_parm is None:
        raise UserError("give --connect (check the autopilot) or --write-parm FILE (a parameter file), or both")
    if args.connect is None and args.apply:
        raise UserError("--apply needs --connect")
    profile = load_profile(args.profile)
    if args.write_parm is not None:
        write_parm(profile, args.write_parm)
        if args.connect is None:
            return 0
    channels = swash = None
    linkage = []
    if profile.actuators is not None:
        channels = dict(profile.actuators.channels)
        swash = profile.actuators.swashplate
        try:
            linkage = parameters(profile)
        except ProfileError as exc:
            print(f"note: servo reversal and trims not checked: {exc}")
    elif args.output == "actuators":
        raise UserError(f"{profile.source_path}: --output actuators needs the profile's 'actuators' section")
    if args.apply and not args.yes and sys.stdin.isatty():  # scripted (no terminal): --apply is the consent
        if input(f"apply changes to the autopilot at {args.connect}? [y/N] ").strip().lower() not in ("y", "yes"):
            print("nothing applied")
            return 1

    key = signing_key_flag(args.signing_key)

    def open_link():
        return Link(args.connect, args.baud)

    try:
        open_link().close()  # fail fast with a clear line on a bad connection string
    except LinkError as exc:
        raise UserError(str(exc)) from None
    try:
        rep = S.run_setup(open_link, args.output, channels, swash, args.apply, linkage=linkage)
    except LinkError as exc:
        print(f"heliflight setup: {exc}", file=sys.stderr)
        return 1
    for p in rep.problems:
        print(f"not set up: {p}")
    if key is not None and rep.ok:
        from heliflight.bridge.signing import setup_signing

        try:
            sysid = setup_signing(args.connect, key, baud=args.baud)
        except LinkError as exc:
            print(f"heliflight setup: signing: {exc}", file=sys.stderr)
            return 1
        print(f"signing set up on system {sysid}: fly with --signing-key {args.signing_key}")
    return 0 if rep.ok else 1


def write_parm(profile, path: str) -> None:
    """The profile's parameter file (``ardupilot_parm.parm_text``) to ``path``; one line said."""
    from heliflight.bridge.ardupilot_parm import parameters, parm_text
    from heliflight.cli import UserError

    text = parm_text(profile)  # ProfileError (no actuators section, ...) before anything is written
    try:
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError as exc:
        raise UserError(f"--write-parm {path}: {exc.strerror or exc}") from None
    print(f"wrote {len(parameters(profile))} parameters to {path}")
