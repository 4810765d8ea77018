"""``analyze`` front end: ``main(argv) -> int`` (standalone) and ``run(...)`` (used by the CLI)."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from typing import Sequence

from heliflight.analysis.metrics import compute_metrics
from heliflight.analysis.readers import FORMATS, LogFormatError, load_log
from heliflight.analysis.report import terminal_summary, write_html


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG", help="record (.hfr), .tlog, DataFlash .bin or .ulg; "
                   "two or more: compare side by side")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML report")
    p.add_argument("--json", metavar="FILE", help="write the metrics as JSON")
    p.add_argument("--plots", metavar="DIR", help="write PNG plots into DIR")
    p.add_argument("--format", choices=FORMATS, help="force the input format (default: detect)")
    p.add_argument("--progress", action="store_true", help="show a progress bar even if stderr is not a TTY")
    p.add_argument("-q", "--quiet", action="store_true", help="no terminal summary")


def _clean(obj):
    """JSON-safe: NaN/inf -> null, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        try:
            obj = obj.item()
        except (ValueError, TypeError):
            return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def run(logs: Sequence[str], html: str | None = None, json_path: str | None = None, plots: str | None = None,
        fmt: str | None = None, progress: bool = False, quiet: bool = False, out=None, err=None) -> list[dict]:
    """Analyse the logs; raises LogFormatError (one line, names the file) for unreadable input."""
    out = out or sys.stdout
    err = err or sys.stderr
    loaded = []
    for path in logs:
        log = load_log(path, progress=progress, fmt=fmt)
        msg = log.recovered_message()
        if msg:
            print(f"warning: {msg}", file=err)
        loaded.append(log)
    metrics = [compute_metrics(log) for log in loaded]
    written = {}
    if plots or html:
        from heliflight.analysis.plots import write_plots

        plot_dir = plots or tempfile.mkdtemp(prefix="heliflight-plots-")
        written = write_plots(loaded, plot_dir)
    if html:
        title = "heliflight analysis: " + ", ".join(l.label for l in loaded)
        write_html(html, metrics, written, title=title)
    if json_path:
        doc = metrics[0] if len(metrics) == 1 else {"compare": True, "logs": metrics}
        with open(json_path, "w", encoding="utf-8") as f:
            json.dump(_clean(doc), f, indent=1)
    if not quiet:
        print(terminal_summary(metrics), file=out)
        outputs = [p for p in (html, json_path) if p] + ([f"{len(written)} plots in {plots}"] if plots else [])
        if outputs:
            print("wrote: " + ", ".join(outputs), file=out)
    return metrics


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="heliflight-analyze", description="Analyse flight logs.")
    add_arguments(p)
    a = p.parse_args(argv)
    try:
        run(a.logs, a.html, a.json, a.plots, a.format, a.progress, a.quiet)
    except (LogFormatError, OSError) as exc:
        print(f"heliflight analyze: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
