"""Plots of simulation results (matplotlib, Agg): seed 000 Figs. 3, 5 and 7 style.

Fig. 3: 3-D path against the reference; Fig. 5: position and yaw tracking errors;
Fig. 7: disturbance estimates against the truth. Heights are drawn up-positive (-z NED).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from heliflight.metrics import wrap_pi_array
from heliflight.types import DISTURBANCE_NAMES


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("plots need matplotlib: pip install 'heliflight[plots]'") from exc
    return plt


def plot_results(results: list, path: str | Path) -> Path:
    """One PNG with the 3-D path, tracking errors and disturbance estimates of each result."""
    plt = _plt()
    fig = plt.figure(figsize=(16, 13))
    gs = fig.add_gridspec(4, 4)
    ax3 = fig.add_subplot(gs[0:2, 0:2], projection="3d")
    r0 = results[0]
    ax3.plot(r0.ref_pos_ned_m[:, 0], r0.ref_pos_ned_m[:, 1], -r0.ref_pos_ned_m[:, 2], "k--", lw=1, label="reference")
    for r in results:
        ax3.plot(r.x[:, 0], r.x[:, 1], -r.x[:, 2], lw=1.2, label=r.controller)
    ax3.set_xlabel("x north [m]")
    ax3.set_ylabel("y east [m]")
    ax3.set_zlabel("height [m]")
    ax3.set_title("3-D trajectory (cf. seed 000 Fig. 3)")
    ax3.legend(fontsize=8)
    labels = ("e_x [m]", "e_y [m]", "e_z [m]", "e_psi [rad]")
    for i in range(4):
        ax = fig.add_subplot(gs[i // 2, 2 + i % 2])
        for r in results:
            e = wrap_pi_array(r.ref_yaw_rad - r.x[:, 8]) if i == 3 else r.ref_pos_ned_m[:, i] - r.x[:, i]
            ax.plot(r.t_s, e, lw=1, label=r.controller)
        ax.set_title(f"tracking error {labels[i]} (cf. Fig. 5)", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for i, name in enumerate(DISTURBANCE_NAMES):
        ax = fig.add_subplot(gs[2 + i // 3, i % 3])
        ax.plot(r0.t_s, r0.d_true[:, i], "k", lw=1.5, label="truth")
        for r in results:
            if np.all(np.isfinite(r.d_hat[:, i])):
                ax.plot(r.t_s, r.d_hat[:, i], lw=1, label=f"{r.controller} estimate")
        ax.set_title(f"{name}: estimate vs truth (cf. Fig. 7)", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax = fig.add_subplot(gs[2, 3])
    for r in results:
        for i, (n, ls) in enumerate(zip(("col", "lon", "lat", "ped"), ("-", "--", ":", "-."))):
            ax.plot(r.t_s, r.u_rad[:, i], ls=ls, lw=1, label=f"d{n} {r.controller}")
    ax.set_title("inputs [rad from trim] (cf. Fig. 6)", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    ax = fig.add_subplot(gs[3, 3])
    for r in results:
        ax.plot(r.t_s, np.degrees(r.x[:, 6]), lw=1, label=f"roll {r.controller}")
        ax.plot(r.t_s, np.degrees(r.x[:, 7]), lw=1, ls=":", label=f"pitch {r.controller}")
    ax.set_title("roll / pitch [deg] (cf. Fig. 10)", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    fig.suptitle(f"{', '.join(r.controller for r in results)} on scenario '{r0.scenario}'")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
