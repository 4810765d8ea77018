"""``heliflight keygen FILE``: a new MAVLink 2 signing key (32 random bytes as 64 hex digits, mode 0600)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("keygen", help="make a MAVLink 2 signing key file (for sitl/fly/setup --signing-key)")
    p.add_argument("file", metavar="FILE", help="where to write the key (never overwritten without --force)")
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(func=run)


def run(args) -> int:
    from heliflight.bridge.signing import SigningKeyError, write_key_file
    from heliflight.cli import UserError

    try:
        write_key_file(args.file, force=args.force)
    except SigningKeyError as exc:
        raise UserError(str(exc)) from None
    print(f"signing key written to {args.file} (keep it secret; load it on the vehicle with "
          f"'heliflight setup --signing-key {args.file}' over a trusted link)")
    return 0
