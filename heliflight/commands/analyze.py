"""``heliflight analyze LOG [LOG2 ...] [--html F] [--json F] [--plots DIR]``: flight-log analysis."""
from __future__ import annotations


def register(sub) -> None:
    from heliflight.analysis.cli import add_arguments

    p = sub.add_parser("analyze", help="analyse flight logs (record, .tlog, DataFlash .bin, .ulg); compare several",
                       description="Metrics, plots and an HTML report of one or more flight logs "
                                   "(two or more: side by side). See docs/analyze.md.")
    add_arguments(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from heliflight.analysis.cli import run
    from heliflight.analysis.readers import LogFormatError
    from heliflight.cli import UserError

    try:
        run(args.logs, args.html, args.json, args.plots, args.format, args.progress, args.quiet)
    except LogFormatError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot write output: {exc}") from None
    return 0
