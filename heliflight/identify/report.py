"""Plots and a short HTML report of measured vs predicted responses (matplotlib, Agg)."""
from __future__ import annotations

import html
from pathlib import Path

from heliflight.identify.run import Identification, Trace


def _plot(tr: Trace, path: Path, ylabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.step(tr.command[0], tr.command[1], where="post", color="0.6", lw=1, label="command")
    ax.plot(tr.t_s, tr.measured, "k.", ms=3, label="measured")
    ax.plot(tr.t_s, tr.predicted, "r-", lw=1.2, label=f"model ({tr.role}), VAF {tr.vaf_pct:.1f} %")
    ax.set_xlim(tr.t_s[0], tr.t_s[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(tr.label, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _axis_rows(ar, label: str, stem: str, ylabel: str, out_dir: Path, rows: list, figs: list) -> None:
    """One fitted axis (rate loop or servo -> rate): its table row and a plot per manoeuvre."""
    f = ar.fit
    if f is None:
        rows.append(f"<tr><td>{label}</td><td colspan=7>not identified: {html.escape(ar.problem or '')}</td></tr>")
        return
    vv = ar.validation_vaf_pct
    rows.append(f"<tr><td>{label}</td><td>{f.gain:.3f}</td><td>{f.wn_rad_s:.2f}</td><td>{f.zeta:.3f}</td>"
                f"<td>{1000 * f.delay_s:.0f}</td><td>{f.vaf_pct:.1f}</td>"
                f"<td>{'-' if vv is None else f'{vv:.1f}'}</td><td>{html.escape(ar.source)}</td></tr>")
    for k, tr in enumerate(ar.traces):
        name = f"{stem}_{k}.png"
        _plot(tr, out_dir / name, ylabel)
        figs.append(name)


def write_report(ident: Identification, out_dir: Path, profile_path: Path | None = None) -> Path:
    """``out_dir/index.html`` with one table of fits and one plot per manoeuvre."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, figs = [], []
    for axis, ar in ident.axes.items():
        _axis_rows(ar, f"{axis} rate loop", f"rate_{axis}", f"{axis} rate [rad/s]", out_dir, rows, figs)
    if ident.heave is not None:
        h = ident.heave.fit
        if h is None:
            rows.append(f"<tr><td>heave</td><td colspan=7>not identified: {html.escape(ident.heave.problem or '')}</td></tr>")
        else:
            rows.append(f"<tr><td>heave</td><td colspan=4>Zw {h.z_w_1_s:.3f} 1/s, Zc {h.z_c_m_s2:.2f} m/s^2 per unit, "
                        f"hover collective {h.hover_collective:.3f}, delay {1000 * h.delay_s:.0f} ms</td>"
                        f"<td>{h.vaf_pct:.1f}</td><td>-</td><td>{html.escape(ident.heave.source)}</td></tr>")
            for k, tr in enumerate(ident.heave.traces):
                name = f"heave_{k}.png"
                _plot(tr, out_dir / name, "w (NED) [m/s]")
                figs.append(name)
    if ident.angular is not None:
        a = ident.angular.fit
        if a is None:
            rows.append(f"<tr><td>A, B</td><td colspan=7>not identified: {html.escape(ident.angular.problem or '')}</td></tr>")
        for axis, ar in ident.angular.axes.items() if a is not None else ():
            f = ar.fit
            label = (f"{axis} servo -> rate (A {-1 / f.tau_s:.1f} 1/s, B {f.gain / f.tau_s:.0f} 1/s<sup>2</sup>)"
                     if f is not None else f"{axis} servo")
            _axis_rows(ar, label, f"servo_{axis}", f"{axis} rate [rad/s] (servo input [rad])", out_dir, rows, figs)
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>heliflight identify</title>
<style>body{{font-family:sans-serif;max-width:60em}}td,th{{border:1px solid #ccc;padding:2px 6px}}table{{border-collapse:collapse}}</style>
</head><body><h1>Identification</h1>
<p>Logs: {html.escape(', '.join(ident.logs))}; output {ident.output}.
{f'Profile: {html.escape(str(profile_path))}.' if profile_path else ''}</p>
<p>Rate loop model: y = K wn<sup>2</sup>/(s<sup>2</sup>+2&zeta;wn s+wn<sup>2</sup>) e<sup>-sT</sup> u + bias;
VAF = 1 - var(y - y&#770;)/var(y). Validation: the model predicts a manoeuvre it was not fitted on.</p>
<table><tr><th>model</th><th>K</th><th>wn [rad/s]</th><th>&zeta;</th><th>T [ms]</th><th>VAF fit [%]</th>
<th>VAF validation [%]</th><th>log</th></tr>
{''.join(rows)}</table>
{''.join(f'<p><img src="{n}"></p>' for n in figs)}
</body></html>"""
    index = out_dir / "index.html"
    index.write_text(page)
    return index
