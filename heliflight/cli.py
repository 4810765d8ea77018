"""Command-line interface: ``heliflight <command>`` (also ``python -m heliflight``).

Each command lives in its own module exposing ``register(subparsers)``, which adds a parser whose
``func(args) -> int`` runs it. Bad input gives a one-line error and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# one module per command; each has register(subparsers)
COMMAND_MODULES = [
    "heliflight.commands.sim",
    "heliflight.commands.sitl",
    "heliflight.commands.fly",
    "heliflight.commands.setup",
    "heliflight.commands.demo",
    "heliflight.commands.analyze",
    "heliflight.commands.compare",
    "heliflight.commands.keygen",
    "heliflight.commands.identify",
    "heliflight.commands.physics",
]


class UserError(Exception):
    """An error caused by the user's input: printed as one line, exit code 2."""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("heliflight")
    except PackageNotFoundError:  # a source tree on PYTHONPATH, not installed
        return "(not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="heliflight", description="Offboard flight control for small traditional helicopters."
    )
    parser.add_argument("--version", action="version", version=f"heliflight {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from heliflight.profile import ProfileError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (UserError, ProfileError, FileNotFoundError) as exc:
        print(f"heliflight {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"heliflight {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
