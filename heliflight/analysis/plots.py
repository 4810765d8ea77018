"""PNG plots (matplotlib, Agg). Each function overlays one or more logs and returns the file
written, or None when no log has the data. ``write_plots`` writes every applicable plot."""
from __future__ import annotations

import os
from typing import Callable, Sequence

import numpy as np

from heliflight.analysis.metrics import spectrum, tracking_error
from heliflight.analysis.series import LogData

DPI = 110


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return path


def _title(logs: Sequence[LogData], what: str) -> str:
    return f"{what}: {logs[0].label}" if len(logs) == 1 else f"{what}: " + " vs ".join(l.label for l in logs)


def _colors(n: int):
    return [f"C{i % 10}" for i in range(n)]


def gapped(t: np.ndarray, v: np.ndarray, factor: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN rows where the sample interval exceeds ``factor`` x median, so lines break at
    gaps (e.g. a reference that is only logged while a position controller runs)."""
    if len(t) < 3:
        return t, v
    dt = np.diff(t)
    big = np.nonzero(dt > factor * max(np.median(dt), 1e-9))[0]
    if not big.size:
        return t, v
    return (np.insert(t, big + 1, np.nan), np.insert(v.astype(float), big + 1, np.nan, axis=0))


def plot_path_3d(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.pos_ned_m is not None]
    if not have:
        return None
    plt = _plt()
    fig = plt.figure(figsize=(7.5, 6))
    ax = fig.add_subplot(111, projection="3d")
    for l, c in zip(have, _colors(len(have))):
        p = l.signals.pos_ned_m.values
        ax.plot(p[:, 1], p[:, 0], -p[:, 2], color=c, label=f"{l.label} estimate")
        r = l.signals.ref_pos_ned_m
        if r is not None:
            _, rv = gapped(r.t_s, r.values)
            ax.plot(rv[:, 1], rv[:, 0], -rv[:, 2], "--", color=c, alpha=0.7, label=f"{l.label} reference")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_zlabel("up [m]")
    ax.set_title(_title(have, "3-D path"))
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_path_top(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.pos_ned_m is not None]
    if not have:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6))
    for l, c in zip(have, _colors(len(have))):
        p = l.signals.pos_ned_m.values
        ax.plot(p[:, 1], p[:, 0], color=c, label=f"{l.label} estimate")
        ax.plot(p[:1, 1], p[:1, 0], "o", color=c)
        r = l.signals.ref_pos_ned_m
        if r is not None:
            _, rv = gapped(r.t_s, r.values)
            ax.plot(rv[:, 1], rv[:, 0], "--", color=c, alpha=0.7, label=f"{l.label} reference")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(_title(have, "top view (o = start)"))
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_error(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.pos_ned_m is not None and l.signals.ref_pos_ned_m is not None]
    if not have:
        return None
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for l, c in zip(have, _colors(len(have))):
        t, err = gapped(*tracking_error(l.signals.pos_ned_m, l.signals.ref_pos_ned_m))
        for k, ax in enumerate(axs):
            ax.plot(t, err[:, k], color=c, lw=0.9, label=l.label)
    for k, (ax, a) in enumerate(zip(axs, "xyz")):
        ax.set_ylabel(f"e_{a} (NED) [m]")
        ax.grid(True, alpha=0.3)
        ax.axhline(0, color="k", lw=0.5)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title(_title(have, "position error (reference - estimate)"))
    return _save(fig, path)


def plot_attitude(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.euler_rad is not None]
    if not have:
        return None
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for l, c in zip(have, _colors(len(have))):
        e = l.signals.euler_rad
        for k, ax in enumerate(axs):
            ax.plot(e.t_s, np.degrees(e.values[:, k]), color=c, lw=0.9, label=l.label)
    for ax, name in zip(axs, ("roll", "pitch", "yaw")):
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title(_title(have, "attitude (ZYX Euler, FRD -> NED)"))
    return _save(fig, path)


def plot_inputs(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.inputs is not None]
    if not have:
        return None
    labels: list[str] = []
    for l in have:
        labels += [x for x in l.signals.inputs.labels if x not in labels]
    plt = _plt()
    fig, axs = plt.subplots(len(labels), 1, figsize=(9, 1.6 + 1.5 * len(labels)), sharex=True, squeeze=False)
    axs = axs[:, 0]
    for l, c in zip(have, _colors(len(have))):
        u = l.signals.inputs
        for k, lab in enumerate(u.labels):
            ax = axs[labels.index(lab)]
            ax.plot(u.t_s, u.values[:, k], color=c, lw=0.9, label=l.label)
            if l.signals.input_min is not None:
                ax.axhline(l.signals.input_min[k], color=c, ls=":", lw=1)
            if l.signals.input_max is not None:
                ax.axhline(l.signals.input_max[k], color=c, ls=":", lw=1)
            sat = l.signals.saturation
            if sat is not None and lab in sat.labels:
                flag = sat.values[:, sat.labels.index(lab)] > 0.5
                if flag.any():
                    ax.fill_between(sat.t_s, 0, 1, where=flag, transform=ax.get_xaxis_transform(),
                                    color=c, alpha=0.15, step="post")
    unit = have[0].signals.inputs.unit
    for ax, lab in zip(axs, labels):
        ax.set_ylabel(f"{lab} [{unit}]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title(_title(have, "inputs (dotted: limits, shaded: saturated)"))
    return _save(fig, path)


def plot_disturbance(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.d_hat is not None]
    if not have:
        return None
    labels: list[str] = []
    for l in have:
        labels += [x for x in l.signals.d_hat.labels if x not in labels]
    plt = _plt()
    ncol = 2 if len(labels) > 3 else 1
    nrow = (len(labels) + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(10, 1.8 + 1.8 * nrow), sharex=True, squeeze=False)
    flat = axs.ravel()
    for l, c in zip(have, _colors(len(have))):
        d, tr = l.signals.d_hat, l.signals.truth_d
        for k, lab in enumerate(d.labels):
            ax = flat[labels.index(lab)]
            ax.plot(d.t_s, d.values[:, k], color=c, lw=0.9, label=f"{l.label} estimate")
            if tr is not None and lab in tr.labels:
                ax.plot(tr.t_s, tr.values[:, tr.labels.index(lab)], "--", color=c, alpha=0.7, label=f"{l.label} truth")
    for ax, lab in zip(flat, labels):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    for ax in flat[len(labels):]:
        ax.set_visible(False)
    flat[0].legend(fontsize=7)
    flat[0].set_title(_title(have, "disturbance estimates"))
    return _save(fig, path)


def plot_loop_period(logs: Sequence[LogData], path: str) -> str | None:
    have = [l for l in logs if l.signals.loop_period_s is not None and len(l.signals.loop_period_s)]
    if not have:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    allp = np.concatenate([l.signals.loop_period_s.values[:, 0] for l in have]) * 1e3
    allp = allp[np.isfinite(allp)]
    bins = np.linspace(allp.min(), allp.max() + 1e-9, 60) if allp.size else 10
    for l, c in zip(have, _colors(len(have))):
        p = l.signals.loop_period_s.values[:, 0] * 1e3
        ax.hist(p[np.isfinite(p)], bins=bins, color=c, alpha=0.5, label=l.label)
    ax.set_yscale("log")
    ax.set_xlabel("loop period [ms]")
    ax.set_ylabel("cycles")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(_title(have, "loop period"))
    return _save(fig, path)


def plot_spectrum(logs: Sequence[LogData], path: str) -> str | None:
    sources = [(l, key, sig) for l in logs for key, sig in (("gyro", l.signals.gyro_rad_s), ("accel", l.signals.accel_m_s2))
               if sig is not None and len(sig) >= 32]
    if not sources:
        return None
    keys = [k for k in ("gyro", "accel") if any(s[1] == k for s in sources)]
    plt = _plt()
    fig, axs = plt.subplots(len(keys), 1, figsize=(9, 3.3 * len(keys)), squeeze=False)
    axs = axs[:, 0]
    colors = dict(zip([l.path for l in logs], _colors(len(logs))))
    styles = ["-", "--", ":"]
    for l, key, sig in sources:
        sp = spectrum(sig)
        if sp is None:
            continue
        f, p, _ = sp
        ax = axs[keys.index(key)]
        for k, lab in enumerate(sig.labels):
            ax.semilogy(f[1:], p[1:, k], styles[k % 3], color=colors[l.path], lw=0.9, label=f"{l.label} {lab}")
    for ax, key in zip(axs, keys):
        unit = "(rad/s)^2/Hz" if key == "gyro" else "(m/s^2)^2/Hz"
        ax.set_ylabel(f"{key} PSD [{unit}]")
        ax.set_xlabel("f [Hz]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    axs[0].set_title(_title(logs, "vibration spectrum (Welch PSD)"))
    return _save(fig, path)


PLOTS: dict[str, Callable[[Sequence[LogData], str], str | None]] = {
    "path_3d": plot_path_3d,
    "path_top": plot_path_top,
    "error": plot_error,
    "attitude": plot_attitude,
    "inputs": plot_inputs,
    "disturbance": plot_disturbance,
    "loop_period": plot_loop_period,
    "spectrum": plot_spectrum,
}


def write_plots(logs: Sequence[LogData], out_dir: str) -> dict[str, str]:
    """Write every plot that at least one log has data for: {plot name: file path}."""
    os.makedirs(out_dir, exist_ok=True)
    out = {}
    for name, fn in PLOTS.items():
        p = fn(logs, os.path.join(out_dir, f"{name}.png"))
        if p is not None:
            out[name] = p
    return out
