"""Summary table (terminal and HTML) and the self-contained HTML report."""
from __future__ import annotations

import base64
import html
import math
import os
from typing import Sequence


def _num(v, fmt: str = "{:.3f}", scale: float = 1.0) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt.format(v * scale)


def _get(m: dict, *keys):
    for k in keys:
        if not isinstance(m, dict) or k not in m:
            return None
        m = m[k]
    return m


def summary_rows(m: dict) -> list[tuple[str, str]]:
    """(label, value) rows of the most important metrics; '-' where a log lacks the data."""
    rows = [("format", m["format"]), ("duration [s]", _num(m.get("duration_s"), "{:.2f}")),
            ("messages", str(m.get("n_messages", "-"))),
            ("complete", "yes" if m.get("complete") else f"NO: {m.get('problem')}")]
    modes = m.get("modes") or []
    rows.append(("modes", " > ".join(f"{x['mode']}@{x['t_s']:.1f}s" for x in modes[:8])
                 + (" ..." if len(modes) > 8 else "") or "-"))
    arm = m.get("arming") or []
    rows.append(("arm/disarm", ", ".join(f"{'arm' if a['armed'] else 'disarm'}@{a['t_s']:.1f}s" for a in arm[:6]) or "-"))
    rows.append(("failsafes / statustexts", f"{m.get('n_failsafes', 0)} / {m.get('n_statustexts', 0)}"))
    pl = m.get("packet_loss")
    if pl is not None:
        rows.append((f"packet loss ({pl.get('source', 'all')})",
                     f"{pl['lost']} of {pl['received'] + pl['lost']} ({pl['loss_pct']:.2f} %)"))
    for a in "xyz":
        rows.append((f"RMS error {a} [m]", _num(_get(m, "rms_error_m", a))))
    for a in "xyz":
        rows.append((f"max error {a} [m]", _num(_get(m, "max_error_m", a))))
    if "estimation_rms_error_m" in m:
        rows.append(("estimation RMS error x/y/z [m]",
                     " / ".join(_num(m["estimation_rms_error_m"].get(a)) for a in "xyz")))
    lp = m.get("loop_period_s")
    rows.append(("loop period p50/p99/max [ms]",
                 " / ".join(_num(_get(lp, k), "{:.2f}", 1e3) for k in ("p50", "p99", "max")) if lp else "-"))
    rows.append(("loop overruns", f"{m['loop_overruns']} ({m['loop_overrun_pct']:.2f} %)" if "loop_overruns" in m else "-"))
    for key, label in (("telemetry_age_s", "telemetry age p50/p99/max [ms]"),
                       ("telemetry_to_setpoint_latency_s", "tel->setpoint latency p50/p99/max [ms]")):
        st = m.get(key)
        rows.append((label, " / ".join(_num(_get(st, k), "{:.2f}", 1e3) for k in ("p50", "p99", "max")) if st else "-"))
    act = m.get("actuators")
    if act:
        chans = [k for k in act if isinstance(act[k], dict)]
        sat = [f"{c} {act[c]['saturated_pct']:.1f}%" for c in chans if act[c].get("saturated_pct") is not None]
        rows.append(("time saturated", ", ".join(sat) if sat else "-"))
        rows.append((f"inputs range [{act.get('unit', '')}]",
                     ", ".join(f"{c} {_num(act[c]['min'], '{:.4g}')}..{_num(act[c]['max'], '{:.4g}')}" for c in chans[:8])))
    d = m.get("disturbance_estimates")
    if d:
        rows.append(("disturbance RMS est. error", ", ".join(
            f"{k} {_num(v.get('rms_estimation_error'), '{:.3g}')}" for k, v in d.items()) if any(
            "rms_estimation_error" in v for v in d.values()) else "-"))
    att = m.get("attitude_extremes_rad")
    rows.append(("max |roll| / |pitch| [deg]", f"{_num(_get(att, 'roll_max_abs'), '{:.1f}', 180 / math.pi)} / "
                 f"{_num(_get(att, 'pitch_max_abs'), '{:.1f}', 180 / math.pi)}" if att else "-"))
    vib = _get(m, "vibration", "gyro")
    rows.append(("gyro PSD peak x/y/z [Hz]", " / ".join(_num(_get(vib, "axes", a, "peak_hz"), "{:.2f}")
                                                        for a in "xyz") if vib else "-"))
    return rows


def comparison_table(metrics: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    """Header (metric + one column per log) and rows, joining the logs' summary rows."""
    per = [summary_rows(m) for m in metrics]
    labels: list[str] = []
    for rows in per:
        labels += [r[0] for r in rows if r[0] not in labels]
    header = ["metric"] + [os.path.basename(m["file"]) for m in metrics]
    table = [[lab] + [dict(rows).get(lab, "-") for rows in per] for lab in labels]
    return header, table


def format_table(header: list[str], rows: list[list[str]], max_width: int = 60) -> str:
    def cut(s: str) -> str:
        return s if len(s) <= max_width else s[: max_width - 3] + "..."

    cells = [[cut(c) for c in header]] + [[cut(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    line = "+".join("-" * (w + 2) for w in widths)
    out = [" | ".join(c.ljust(w) for c, w in zip(cells[0], widths)), line]
    out += [" | ".join(c.ljust(w) for c, w in zip(r, widths)) for r in cells[1:]]
    return "\n".join(out)


def terminal_summary(metrics: Sequence[dict]) -> str:
    return format_table(*comparison_table(metrics))


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:13px}td,th{border:1px solid #bbb;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#eee}img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}.warn{color:#a00}"""


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def write_html(path: str, metrics: Sequence[dict], plots: dict[str, str], title: str = "heliflight flight-log analysis") -> str:
    """One self-contained HTML file: summary table, events, message rates, plots as base64 PNG."""
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    for m in metrics:
        if m.get("recovered"):
            parts.append(f"<p class='warn'>{html.escape(m['recovered'])}</p>")
    parts.append("<h2>Summary</h2>" + _html_table(*comparison_table(metrics)))
    for name, p in plots.items():
        with open(p, "rb") as f:
            b64 = base64.b64encode(f.read()).decode("ascii")
        parts.append(f"<h2>{html.escape(name.replace('_', ' '))}</h2><img alt='{html.escape(name)}' "
                     f"src='data:image/png;base64,{b64}'>")
    for m in metrics:
        label = html.escape(os.path.basename(m["file"]))
        ev = [[f"{e['t_s']:.3f}", e["kind"], e["message"]] for e in m.get("events", [])]
        parts.append(f"<h2>Events: {label}</h2>" + (_html_table(["t [s]", "kind", "message"], ev) if ev else "<p>none</p>"))
        rates = [[k, str(m.get("message_counts", {}).get(k, "")), _num(v, "{:.2f}")]
                 for k, v in m.get("message_rates_hz", {}).items()]
        parts.append(f"<h2>Message rates: {label}</h2>" + _html_table(["message", "count", "rate [Hz]"], rates))
        pl = m.get("packet_loss")
        if pl:
            rows = [[src, str(v["received"]), str(v["lost"]), str(v["duplicates"]), f"{v['loss_pct']:.2f}"]
                    for src, v in pl["per_source"].items()]
            parts.append(f"<h2>Packet loss (sequence gaps): {label}</h2>"
                         + _html_table(["sys/comp", "received", "lost", "duplicates", "loss [%]"], rows))
        segs = m.get("segments")
        if segs:
            rows = [[s["name"], f"{s['t0_s']:.2f}", f"{s['t1_s']:.2f}"] + [_num(s["rms_error_m"][a]) for a in "xyz"]
                    + [_num(s["max_error_m"][a]) for a in "xyz"] for s in segs]
            parts.append(f"<h2>Tracking error per segment: {label}</h2>" + _html_table(
                ["segment", "t0 [s]", "t1 [s]", "RMS x [m]", "RMS y [m]", "RMS z [m]", "max x", "max y", "max z"], rows))
    parts.append("</body></html>")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(parts))
    return path
