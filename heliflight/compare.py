"""Cross-comparison of laws x plants x scenarios with a seeded Monte Carlo of parameter uncertainty.

Every law in ``heliflight.control.registry.FACTORIES`` is flown on every profile in
``hardware_profiles/`` (or the given subsets) with ``simulate``; each run perturbs the plant's
parameters by U(+-perturb) with its own seed. A law without gains in a profile (or without the
model knowledge it needs, e.g. a ``linear_model`` section) is reported as "no gains", a profile
whose model has no SITL plant as "no plant"; neither stops the matrix.
Runs go to a process pool (``jobs``); results are ordered by their spec, so the tables do not
depend on the number of workers.

Per run: RMS and max of the 3-D position error |P - Pd| (m), max tilt acos(cos phi cos theta) (rad),
control effort = RMS of the four inputs (rad), saturation time fraction (any channel saturated),
divergence (``heliflight.sim``: |e| > 50 m, tilt > 80 deg or non-finite state; a law raising on its
input counts as diverged too). Per cell: the means over the non-diverged runs, max error over them,
and the divergence rate over all runs.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import sys
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, TextIO

import numpy as np

METRICS = (
    ("rms_err_m", "RMS error [m]"),
    ("max_err_m", "max error [m]"),
    ("max_tilt_deg", "max tilt [deg]"),
    ("effort_rms_rad", "effort RMS [rad]"),
    ("sat_time_frac", "saturation time [-]"),
    ("divergence_rate", "divergence rate [-]"),
)

# Paper scenario of each airframe; any other profile flies the figure eight scaled to it.
PAPER_SCENARIOS = {
    "xcell60_wang2019": "wang2019",
    "raptor90_zouhuo2016": "zouhuo-compare",
    "vario_martini2010": "martini-gust-0.5",
    "trex250_ppc": "trex-figure8",
}
SCALED_FIGURE8 = "figure8-scaled"
_REF_MASS_KG = 8.2  # seed 000's X-Cell, whose figure eight (10 m x 6 m, climb 6 m) is the unit


@dataclass(frozen=True)
class RunSpec:
    law: str
    profile: str  # path of the profile file
    scenario: str
    seed: int
    duration_s: float | None
    perturb_fraction: float
    control_dt_s: float = 0.02


@dataclass
class RunResult:
    spec: RunSpec
    plant: str  # profile name
    status: str  # ok | diverged | no gains | no plant | error
    metrics: dict = field(default_factory=dict)
    message: str = ""


def scaled_figure8(profile):
    """Seed 000's scenario with the figure eight scaled by (m / 8.2 kg)^(1/3) (in [0.2, 1])."""
    from heliflight.scenarios import make_scenario
    from heliflight.trajectory import ClimbingFigureEight

    mass = None
    for sec in (profile.physics, profile.linear_model):
        if sec is not None and "mass_kg" in sec:
            mass = float(sec["mass_kg"])
            break
    s = 1.0 if mass is None else min(1.0, max(0.2, (mass / _REF_MASS_KG) ** (1.0 / 3.0)))
    base = make_scenario("wang2019-nominal")
    traj = ClimbingFigureEight(climb_m=6.0 * s, x_amp_m=10.0 * s, y_amp_m=6.0 * s, name=SCALED_FIGURE8)
    return dataclasses.replace(base, name=f"{SCALED_FIGURE8}({s:.2f})", trajectory=traj)


def scenario_for(profile, name: str):
    """Scenario ``name`` (a heliflight.scenarios name or ``figure8-scaled``) for ``profile``."""
    from heliflight.scenarios import make_scenario

    return scaled_figure8(profile) if name == SCALED_FIGURE8 else make_scenario(name)


def default_scenario(profile_name: str) -> str:
    return PAPER_SCENARIOS.get(profile_name, SCALED_FIGURE8)


def run_metrics(res) -> dict:
    e = np.linalg.norm(res.x[:, 0:3] - res.ref_pos_ned_m, axis=1)
    tilt = np.arccos(np.clip(np.cos(res.x[:, 6]) * np.cos(res.x[:, 7]), -1.0, 1.0))
    return {
        "rms_err_m": float(np.sqrt(np.mean(e**2))),
        "max_err_m": float(np.max(e)),
        "max_tilt_deg": float(np.degrees(np.max(tilt))),
        "effort_rms_rad": float(np.sqrt(np.mean(res.u_rad**2))),
        "sat_time_frac": float(np.mean(np.any(res.u_sat, axis=1))),
        "duration_s": float(res.duration_s),
    }


def run_one(spec: RunSpec) -> RunResult:
    """One simulation; never raises (the status says what happened)."""
    from heliflight.control.registry import make_controller
    from heliflight.profile import ProfileError, load_profile
    from heliflight.sim import simulate
    from sitl.plants import PLANT_MODULES

    profile = load_profile(spec.profile)
    if spec.law not in profile.controllers:
        return RunResult(spec, profile.name, "no gains")
    if profile.model not in PLANT_MODULES:
        return RunResult(spec, profile.name, "no plant", message=f"no SITL plant for model '{profile.model}'")
    try:  # model knowledge the law needs (e.g. a linear_model section) is part of its "gains"
        make_controller(spec.law, profile)
    except (ProfileError, ValueError) as exc:
        return RunResult(spec, profile.name, "no gains", message=str(exc))
    try:
        sc = dataclasses.replace(scenario_for(profile, spec.scenario), perturb_fraction=spec.perturb_fraction)
        res = simulate(profile, spec.law, sc, seed=spec.seed, duration_s=spec.duration_s,
                       control_dt_s=spec.control_dt_s)
    except Exception as exc:  # a law or plant failing is a result of the comparison, not a crash
        return RunResult(spec, profile.name, "error", message=f"{type(exc).__name__}: {exc}",
                         metrics={"traceback": traceback.format_exc(limit=3)})
    return RunResult(spec, profile.name, "diverged" if res.diverged else "ok", run_metrics(res))


def progress_bar(done: int, total: int, label: str, stream: TextIO, width: int = 30) -> None:
    filled = int(width * done / max(total, 1))
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label[:40]:<40}")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_matrix(specs: list[RunSpec], jobs: int = 1, stream: TextIO | None = sys.stderr) -> list[RunResult]:
    """Run every spec (in a pool of ``jobs`` processes if > 1); results in spec order."""
    out: list[RunResult | None] = [None] * len(specs)
    label = lambda s: f"{s.law} @ {Path(s.profile).stem} seed {s.seed}"  # noqa: E731
    if stream is not None:
        progress_bar(0, len(specs), "", stream)
    if jobs <= 1:
        for i, s in enumerate(specs):
            out[i] = run_one(s)
            if stream is not None:
                progress_bar(i + 1, len(specs), label(s), stream)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(run_one, s): i for i, s in enumerate(specs)}
            for n, f in enumerate(as_completed(futs), 1):
                i = futs[f]
                out[i] = f.result()
                if stream is not None:
                    progress_bar(n, len(specs), label(specs[i]), stream)
    return out  # type: ignore[return-value]


def build_specs(laws: Iterable[str], profiles: Iterable[tuple[str, str]], scenarios: dict[str, str],
                seeds: int, duration_s: float | None, perturb_fraction: float,
                control_dt_s: float = 0.02) -> list[RunSpec]:
    """``profiles`` are (name, path); ``scenarios`` maps profile name -> scenario (default per plant)."""
    return [
        RunSpec(law, path, scenarios.get(name, default_scenario(name)), seed, duration_s, perturb_fraction, control_dt_s)
        for law in laws
        for name, path in profiles
        for seed in range(seeds)
    ]


def aggregate(results: list[RunResult]) -> list[dict]:
    """One row per (law, plant, scenario): means over non-diverged runs, divergence rate."""
    cells: dict[tuple, list[RunResult]] = {}
    for r in results:
        cells.setdefault((r.spec.law, r.plant, r.spec.scenario), []).append(r)
    rows = []
    for (law, plant, scen), rs in cells.items():
        flown = [r for r in rs if r.status in ("ok", "diverged", "error")]
        ok = [r for r in rs if r.status == "ok"]
        row = {"law": law, "plant": plant, "scenario": scen, "runs": len(flown), "ok": len(ok)}
        if not flown:
            row["status"] = rs[0].status
            row.update({k: math.nan for k, _ in METRICS})
        else:
            row["status"] = "ok" if len(ok) == len(flown) else ("diverged" if ok else "all diverged")
            for k in ("rms_err_m", "effort_rms_rad", "sat_time_frac", "max_tilt_deg"):
                row[k] = float(np.mean([r.metrics[k] for r in ok])) if ok else math.nan
            row["max_err_m"] = float(np.max([r.metrics["max_err_m"] for r in ok])) if ok else math.nan
            row["divergence_rate"] = 1.0 - len(ok) / len(flown)
            errs = [r.message for r in flown if r.status == "error"]
            if errs:
                row["status"] += f" ({len(errs)} errors: {errs[0]})"
        rows.append(row)
    return rows


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def write_markdown(rows: list[dict], path: Path, title: str = "heliflight compare") -> None:
    cols = ["law", "plant", "scenario", "runs"] + [k for k, _ in METRICS] + ["status"]
    heads = ["law", "plant", "scenario", "runs"] + [h for _, h in METRICS] + ["status"]
    lines = [f"# {title}", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    laws = sorted({r["law"] for r in rows})
    plants = sorted({r["plant"] for r in rows})
    lines += ["", "## RMS position error [m] over the non-diverged runs (law x plant)", "",
              "| law | " + " | ".join(plants) + " |", "|" + "---|" * (len(plants) + 1)]
    by = {(r["law"], r["plant"]): r for r in rows}
    for law in laws:
        cells = []
        for p in plants:
            r = by.get((law, p))
            if r is None:
                cells.append("-")
            elif r["runs"] == 0 or r["ok"] == 0:
                cells.append(r["status"])
            else:
                cells.append(_fmt(r["rms_err_m"]) + (f" ({_fmt(r['divergence_rate'])} div.)" if r["divergence_rate"] else ""))
        lines.append(f"| {law} | " + " | ".join(cells) + " |")
    path.write_text("\n".join(lines) + "\n")


def write_csv(rows: list[dict], path: Path) -> None:
    cols = ["law", "plant", "scenario", "runs", "ok"] + [k for k, _ in METRICS] + ["status"]
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: r[c] for c in cols})


def write_runs_csv(results: list[RunResult], path: Path) -> None:
    cols = ["law", "plant", "scenario", "seed", "status", "rms_err_m", "max_err_m", "max_tilt_deg",
            "effort_rms_rad", "sat_time_frac", "duration_s", "message"]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in results:
            m = r.metrics
            w.writerow([r.spec.law, r.plant, r.spec.scenario, r.spec.seed, r.status]
                       + [m.get(k, "") for k in cols[5:11]] + [r.message])


def write_plots(rows: list[dict], out_dir: Path) -> list[Path]:
    """One grouped bar chart per metric: plants on the x axis, one bar per law."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    laws = sorted({r["law"] for r in rows})
    plants = sorted({r["plant"] for r in rows})
    by = {(r["law"], r["plant"]): r for r in rows}
    paths = []
    width = 0.8 / max(len(laws), 1)
    for key, label in METRICS:
        fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(plants) + 2), 3.2))
        for i, law in enumerate(laws):
            vals = [by[(law, p)][key] if (law, p) in by else math.nan for p in plants]
            xs = np.arange(len(plants)) + (i - (len(laws) - 1) / 2) * width
            ax.bar(xs, np.nan_to_num(vals, nan=0.0), width, label=law)
            for x, v in zip(xs, vals):
                if math.isnan(v):
                    ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize=6, rotation=90)
        ax.set_xticks(np.arange(len(plants)), plants, fontsize=8)
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
        fig.tight_layout()
        p = out_dir / f"compare_{key}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def write_outputs(results: list[RunResult], out_dir: Path) -> dict[str, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = aggregate(results)
    files = {"markdown": out_dir / "compare.md", "csv": out_dir / "compare.csv", "runs": out_dir / "runs.csv"}
    write_markdown(rows, files["markdown"])
    write_csv(rows, files["csv"])
    write_runs_csv(results, files["runs"])
    try:
        import matplotlib  # noqa: F401  (optional: the 'plots' extra)
    except ImportError:
        print("heliflight compare: matplotlib not installed, no plots (pip install heliflight[plots])", file=sys.stderr)
        return files
    for p in write_plots(rows, out_dir):
        files[p.stem] = p
    return files
