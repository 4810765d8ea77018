"""The README's command table agrees with the CLI: every flag a command's ``--help`` lists is in
its row(s), and every flag a row names exists (argparse's own parser, no subprocess)."""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from heliflight.cli import build_parser

README = Path(__file__).resolve().parent.parent / "README.md"


def _readme_flags() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for line in README.read_text().splitlines():
        m = re.match(r"\| `heliflight (\w+)", line)
        if m:
            usage = line.split(" | ")[0]  # the command cell: usage and its notes
            out.setdefault(m.group(1), set()).update(re.findall(r"--[a-z][a-z0-9-]*", usage))
    return out


def _cli_flags() -> dict[str, set[str]]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {cmd: {o for a in p._actions for o in a.option_strings if o.startswith("--")} - {"--help"}
            for cmd, p in sub.choices.items()}


def test_the_readme_command_table_lists_every_command_and_flag_of_the_cli():
    doc, cli = _readme_flags(), _cli_flags()
    assert set(doc) == set(cli), (sorted(set(cli) - set(doc)), sorted(set(doc) - set(cli)))
    for cmd in cli:
        assert cli[cmd] - doc[cmd] == set(), f"{cmd}: in --help, not in the README's table"
        assert doc[cmd] - cli[cmd] == set(), f"{cmd}: in the README's table, not in --help"
