"""Cross-comparison of laws x plants x scenarios with a seeded Monte Carlo of parameter uncertainty.

Every law in ``heliflight.control.registry.LAWS`` is flown on every profile in
``hardware_profiles/`` (or the given subsets) with ``simulate``; each run perturbs the plant's
parameters by U(+-perturb) with its own seed. A law without gains in a profile (or without the
model knowledge it needs, e.g. a ``linear_model`` section) is reported as "no gains", a profile
whose model has no SITL plant as "no plant"; neither stops the matrix.
A robustness sweep (``SWEEP_KEYS``) flies every cell at every grid point: parameter uncertainty,
state latency, sensor noise and wind (``wind_m_s``: mean horizontal wind from the north with gusts
of std 0.2 x that speed, ``heliflight.sim.wind_for``); a plant that cannot feel wind is "no wind".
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

from sitl.wind import MAX_WIND_M_S

METRICS = (
    ("rms_err_m", "RMS error [m]"),
    ("rms_err_window_m", "RMS error in window [m]"),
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
# per-run errors over the scenario's evaluation window; each cell: mean over seeds and a 95 % interval
WINDOW_METRICS = ("rms_err_window_m", "rms_err_window_x_m", "rms_err_window_y_m", "rms_err_window_z_m",
                  "rms_err_window_yaw_rad")
INTERVAL_METRICS = ("rms_err_m",) + WINDOW_METRICS


@dataclass(frozen=True)
class RunSpec:
    law: str
    profile: str  # path of the profile file
    scenario: str
    seed: int
    duration_s: float | None
    perturb_fraction: float
    control_dt_s: float = 0.02
    latency_ms: float = 0.0
    noise: float = 0.0
    wind_m_s: float = 0.0

    def condition(self) -> tuple:
        """The robustness-sweep coordinates of this run (``SWEEP_KEYS`` order)."""
        return (self.perturb_fraction, self.latency_ms, self.noise, self.wind_m_s)


# --sweep KEY=V1,V2,...: RunSpec field of each key, and the allowed range
SWEEP_KEYS = {"perturb": ("perturb_fraction", 0.0, 0.99), "latency_ms": ("latency_ms", 0.0, 1000.0),
              "noise": ("noise", 0.0, 100.0), "wind_m_s": ("wind_m_s", 0.0, MAX_WIND_M_S)}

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
    from heliflight.sim import REF_MASS_KG, profile_mass_kg
    from heliflight.trajectory import ClimbingFigureEight

    mass = profile_mass_kg(profile)
    s = 1.0 if mass is None else min(1.0, max(0.2, (mass / REF_MASS_KG) ** (1.0 / 3.0)))
    base = make_scenario("wang2019-nominal")
    traj = ClimbingFigureEight(climb_m=6.0 * s, x_amp_m=10.0 * s, y_amp_m=6.0 * s, name=SCALED_FIGURE8)
    return dataclasses.replace(base, name=f"{SCALED_FIGURE8}({s:.2f})", trajectory=traj)


def scenario_for(profile, name: str):
    """Scenario ``name`` (a heliflight.scenarios name or ``figure8-scaled``) for ``profile``."""
    from heliflight.scenarios import make_scenario

    return scaled_figure8(profile) if name == SCALED_FIGURE8 else make_scenario(name)


def default_scenario(profile_name: str) -> str:
    return PAPER_SCENARIOS.get(profile_name, SCALED_FIGURE8)


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan


def run_metrics(res, window_s: tuple[float, float] = (0.0, math.inf)) -> dict:
    """Per-run metrics; ``rms_err_window_*`` over the samples with t in [window_s[0], window_s[1]]."""
    d = res.ref_pos_ned_m - res.x[:, 0:3]
    e = np.linalg.norm(d, axis=1)
    tilt = np.arccos(np.clip(np.cos(res.x[:, 6]) * np.cos(res.x[:, 7]), -1.0, 1.0))
    win = (res.t_s >= window_s[0]) & (res.t_s <= window_s[1])
    yaw_err = (res.ref_yaw_rad[win] - res.x[win, 8] + np.pi) % (2 * np.pi) - np.pi
    return {
        "rms_err_m": float(np.sqrt(np.mean(e**2))),
        "rms_err_window_m": _rms(e[win]),
        "rms_err_window_x_m": _rms(d[win, 0]),
        "rms_err_window_y_m": _rms(d[win, 1]),
        "rms_err_window_z_m": _rms(d[win, 2]),
        "rms_err_window_yaw_rad": _rms(yaw_err),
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
    from heliflight.sim import WindUnsupported, simulate, wind_for
    from sitl.plants import PLANT_MODULES

    path = Path(spec.profile)
    # a worker on another machine has the project elsewhere: find a bundled profile by its name
    profile = load_profile(path if path.exists() else path.stem)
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
        wind = wind_for(profile, spec.wind_m_s) if spec.wind_m_s > 0 else None
        res = simulate(profile, spec.law, sc, seed=spec.seed, duration_s=spec.duration_s,
                       control_dt_s=spec.control_dt_s, latency_s=spec.latency_ms / 1e3, noise_scale=spec.noise,
                       wind=wind)
    except WindUnsupported as exc:
        return RunResult(spec, profile.name, "no wind", message=str(exc))
    except Exception as exc:  # a law or plant failing is a result of the comparison, not a crash
        return RunResult(spec, profile.name, "error", message=f"{type(exc).__name__}: {exc}",
                         metrics={"traceback": traceback.format_exc(limit=3)})
    m = run_metrics(res, sc.eval_window_s)
    m["window_s"] = window_label(sc.eval_window_s)
    return RunResult(spec, profile.name, "diverged" if res.diverged else "ok", m)


def window_label(window_s: tuple[float, float]) -> str:
    """'30-80' for [30, 80] s ('30-end' for an open end)."""
    a, b = window_s
    return f"{a:g}-{'end' if math.isinf(b) else f'{b:g}'}"


def progress_bar(done: int, total: int, label: str, stream: TextIO, width: int = 30) -> None:
    filled = int(width * done / max(total, 1))
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label[:64]:<64}")
    if done == total:
        stream.write("\n")
    stream.flush()


def _label(s: RunSpec) -> str:
    """Progress-bar label: law, profile, seed and the sweep coordinates away from their defaults."""
    cond = " ".join(f"{k}={v:g}" for k, v in zip(CONDITION_COLUMNS[1:], s.condition()[1:]) if v)
    return f"{s.law} @ {Path(s.profile).stem} seed {s.seed}" + (f" {cond}" if cond else "")


def run_matrix(specs: list[RunSpec], jobs: int = 1, stream: TextIO | None = sys.stderr,
               scheduler: str | None = None) -> list[RunResult]:
    """Run every spec; results in spec order, so the tables depend neither on ``jobs`` nor on
    where the runs ran. ``scheduler`` (``tcp://HOST:PORT``): on that Dask distributed cluster
    (``heliflight.compare`` importable on every worker); else in a pool of ``jobs`` processes
    if > 1, else here."""
    out: list[RunResult | None] = [None] * len(specs)
    if stream is not None:
        progress_bar(0, len(specs), "", stream)

    def done(n: int, i: int, res: RunResult) -> None:
        out[i] = res
        if stream is not None:
            progress_bar(n, len(specs), _label(specs[i]), stream)

    if scheduler is not None:
        _run_on_cluster(specs, scheduler, done)
    elif jobs <= 1:
        for i, s in enumerate(specs):
            done(i + 1, i, run_one(s))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(run_one, s): i for i, s in enumerate(specs)}
            for n, f in enumerate(as_completed(futs), 1):
                done(n, futs[f], f.result())
    return out  # type: ignore[return-value]


def _run_on_cluster(specs: list[RunSpec], scheduler: str, done) -> None:
    """Submit every run to the Dask scheduler at ``scheduler``; ``done(n, index, result)`` as they finish."""
    from distributed import Client
    from distributed import as_completed as dask_completed

    with Client(scheduler, timeout="5s") as client:
        futs = client.map(run_one, specs, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        for n, f in enumerate(dask_completed(futs), 1):
            done(n, index[f.key], f.result())


def build_specs(laws: Iterable[str], profiles: Iterable[tuple[str, str]], scenarios: dict[str, str],
                seeds: int, duration_s: float | None, perturb_fraction: float,
                control_dt_s: float = 0.02, sweep: dict[str, list[float]] | None = None) -> list[RunSpec]:
    """``profiles`` are (name, path); ``scenarios`` maps profile name -> scenario (default per plant).
    ``sweep`` maps ``SWEEP_KEYS`` to values: every combination (a grid) is flown for every cell."""
    sweep = sweep or {}
    base = RunSpec("", "", "", 0, duration_s, perturb_fraction, control_dt_s)
    grid = [base]
    for key, values in sweep.items():
        field_name = SWEEP_KEYS[key][0]
        grid = [dataclasses.replace(g, **{field_name: float(v)}) for g in grid for v in values]
    return [
        dataclasses.replace(g, law=law, profile=path, scenario=scenarios.get(name, default_scenario(name)), seed=seed)
        for law in laws
        for name, path in profiles
        for g in grid
        for seed in range(seeds)
    ]


def interval95(values: list[float]) -> float:
    """Half-width of the 95 % confidence interval of the mean (Student t; NaN for fewer than 2)."""
    if len(values) < 2:
        return math.nan
    from scipy.stats import t as student_t

    return float(student_t.ppf(0.975, len(values) - 1) * np.std(values, ddof=1) / math.sqrt(len(values)))


CONDITION_COLUMNS = ("perturb", "latency_ms", "noise", "wind_m_s")


def aggregate(results: list[RunResult]) -> list[dict]:
    """One row per (law, plant, scenario, sweep condition): means over non-diverged runs (with a
    95 % interval for ``INTERVAL_METRICS``), divergence rate."""
    cells: dict[tuple, list[RunResult]] = {}
    for r in results:
        cells.setdefault((r.spec.law, r.plant, r.spec.scenario, r.spec.condition()), []).append(r)
    rows = []
    for (law, plant, scen, cond), rs in cells.items():
        flown = [r for r in rs if r.status in ("ok", "diverged", "error")]
        ok = [r for r in rs if r.status == "ok"]
        row = {"law": law, "plant": plant, "scenario": scen, **dict(zip(CONDITION_COLUMNS, cond)),
               "window_s": next((r.metrics["window_s"] for r in flown if "window_s" in r.metrics), ""),
               "runs": len(flown), "ok": len(ok)}
        for k in INTERVAL_METRICS:
            row[f"{k}_ci95"] = math.nan
        if not flown:
            row["status"] = rs[0].status
            row.update({k: math.nan for k, _ in METRICS})
            row.update({k: math.nan for k in WINDOW_METRICS})
        else:
            row["status"] = "ok" if len(ok) == len(flown) else ("diverged" if ok else "all diverged")
            for k in ("rms_err_m", "effort_rms_rad", "sat_time_frac", "max_tilt_deg") + WINDOW_METRICS:
                row[k] = float(np.mean([r.metrics[k] for r in ok])) if ok else math.nan
            for k in INTERVAL_METRICS:
                row[f"{k}_ci95"] = interval95([r.metrics[k] for r in ok])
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


def _swept(rows: list[dict]) -> list[str]:
    """The condition columns that take more than one value (the sweep's axes)."""
    return [c for c in CONDITION_COLUMNS if len({r[c] for r in rows}) > 1]


def _pm(r: dict, k: str) -> str:
    ci = r.get(f"{k}_ci95", math.nan)
    return _fmt(r[k]) + ("" if math.isnan(ci) else f" ± {_fmt(ci)}")


def condition_label(r: dict, keys: list[str]) -> str:
    return " ".join(f"{k}={r[k]:g}" for k in keys)


def write_markdown(rows: list[dict], path: Path, title: str = "heliflight compare") -> None:
    swept = _swept(rows)
    cols = ["law", "plant", "scenario", *swept, "window_s", "runs"] + [k for k, _ in METRICS] + ["status"]
    heads = ["law", "plant", "scenario", *swept, "window [s]", "runs"] + [h for _, h in METRICS] + ["status"]
    lines = [f"# {title}", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    lines += ["", "## RMS error in each scenario's evaluation window (mean over seeds ± 95 % interval)", "",
              "| law | plant | " + "".join(f"{c} | " for c in swept) + "window [s] | 3-D [m] | x [m] | y [m] | z [m] | yaw [rad] |",
              "|" + "---|" * (8 + len(swept))]
    for r in rows:
        if r["ok"]:
            lines.append(f"| {r['law']} | {r['plant']} | " + "".join(f"{r[c]:g} | " for c in swept) + f"{r['window_s']} | "
                         + " | ".join(_pm(r, k) for k in WINDOW_METRICS) + " |")
    if not swept:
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


def write_heatmaps(rows: list[dict], out_dir: Path) -> list[Path]:
    """Robustness sweep: one heat map per metric (window RMS error, divergence rate), a row per
    law @ plant and a column per sweep point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    swept = _swept(rows)
    conds = sorted({tuple(r[c] for c in CONDITION_COLUMNS) for r in rows})
    cells = sorted({(r["law"], r["plant"]) for r in rows})
    by = {(r["law"], r["plant"], tuple(r[c] for c in CONDITION_COLUMNS)): r for r in rows}
    labels = [" ".join(f"{k}={v:g}" for k, v in zip(CONDITION_COLUMNS, c) if k in swept) for c in conds]
    paths = []
    for key, label in (("rms_err_window_m", "RMS error in window [m]"), ("divergence_rate", "divergence rate [-]")):
        grid = np.array([[by[(law, pl, c)][key] if (law, pl, c) in by else math.nan for c in conds] for law, pl in cells])
        fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(conds) + 3), max(2.5, 0.45 * len(cells) + 1.5)))
        im = ax.imshow(np.ma.masked_invalid(grid), aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(conds)), labels, rotation=30, ha="right", fontsize=7)
        ax.set_yticks(range(len(cells)), [f"{law} @ {pl}" for law, pl in cells], fontsize=7)
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                ax.text(j, i, _fmt(float(grid[i, j])), ha="center", va="center", fontsize=6, color="w")
        fig.colorbar(im, ax=ax, label=label)
        ax.set_title(label, fontsize=9)
        fig.tight_layout()
        p = out_dir / f"sweep_{key}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


CSV_COLUMNS = (["law", "plant", "scenario", *CONDITION_COLUMNS, "window_s", "runs", "ok", "rms_err_m", "rms_err_m_ci95"]
               + [c for k in WINDOW_METRICS for c in (k, f"{k}_ci95")]
               + ["max_err_m", "max_tilt_deg", "effort_rms_rad", "sat_time_frac", "divergence_rate", "status"])


def write_csv(rows: list[dict], path: Path) -> None:
    cols = CSV_COLUMNS
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: r[c] for c in cols})


def write_runs_csv(results: list[RunResult], path: Path) -> None:
    values = ["rms_err_m", *WINDOW_METRICS, "max_err_m", "max_tilt_deg", "effort_rms_rad", "sat_time_frac",
              "duration_s", "window_s"]
    cols = ["law", "plant", "scenario", *CONDITION_COLUMNS, "seed", "status", *values, "message"]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in results:
            m = r.metrics
            w.writerow([r.spec.law, r.plant, r.spec.scenario, *r.spec.condition(), r.spec.seed, r.status]
                       + [m.get(k, "") for k in values] + [r.message])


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
    for p in write_heatmaps(rows, out_dir) if _swept(rows) else write_plots(rows, out_dir):
        files[p.stem] = p
    return files
