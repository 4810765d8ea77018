"""``heliflight compare``: laws x plants x scenarios Monte Carlo, Markdown/CSV tables and plots."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def _csv_list(text: str | None) -> list[str] | None:
    return None if text is None else [t.strip() for t in text.split(",") if t.strip()]


def register(sub) -> None:
    p = sub.add_parser("compare", help="fly every law on every plant (Monte Carlo) and tabulate the results")
    p.add_argument("--laws", help="comma-separated laws (default: every registered law)")
    p.add_argument("--profiles", help="comma-separated profile names or paths (default: hardware_profiles/*.yaml)")
    p.add_argument("--scenario", action="append", default=[], metavar="[PROFILE=]NAME",
                   help="scenario for all plants, or for one (repeatable); default: each plant's paper "
                        "scenario, else the figure eight scaled to the airframe ('figure8-scaled')")
    p.add_argument("--seeds", type=int, default=5, help="Monte Carlo runs per cell (seeds 0..N-1; default 5)")
    p.add_argument("--perturb", type=float, default=0.1, help="parameter uncertainty fraction (default 0.1 = +-10 %%)")
    p.add_argument("--duration", type=float, default=None, help="seconds per run (default: the scenario's)")
    p.add_argument("--control-dt", type=float, default=0.02, help="control period [s] (default 0.02)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: all cores; ignored with --scheduler)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed scheduler's workers instead (pip install heliflight[cluster])")
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="robustness grid (repeatable; every combination): perturb (fraction), latency_ms "
                        "(state delay), noise (x the SITL's default sensor noise), wind_m_s (mean wind from "
                        "the north, gusts 0.2 x it); adds sweep heat maps")
    p.add_argument("--out", default="compare_out", help="output directory (default compare_out)")
    p.set_defaults(func=run)


def run(args) -> int:
    from heliflight.cli import UserError
    from heliflight.compare import SCALED_FIGURE8, SWEEP_KEYS, build_specs, run_matrix, write_outputs
    from heliflight.control.registry import FACTORIES
    from heliflight.profile import PROFILE_DIR, load_profile, resolve_profile_path
    from heliflight.scenarios import SCENARIOS

    if args.seeds < 1:
        raise UserError(f"--seeds must be at least 1, got {args.seeds}")
    if args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration}")
    if not (0.0 <= args.perturb < 1.0):
        raise UserError(f"--perturb must be in [0, 1), got {args.perturb}")
    if not (1e-3 <= args.control_dt <= 0.1):
        raise UserError(f"--control-dt must be in [0.001, 0.1] s, got {args.control_dt}")
    laws = _csv_list(args.laws) or sorted(FACTORIES)
    unknown = [law for law in laws if law not in FACTORIES]
    if unknown:
        raise UserError(f"unknown law '{unknown[0]}'; available: {sorted(FACTORIES)}")
    names = _csv_list(args.profiles)
    paths = [resolve_profile_path(n) for n in names] if names else sorted(PROFILE_DIR.glob("*.yaml"))
    profiles = [(load_profile(p).name, str(p)) for p in paths]  # validates every profile up front
    scen_all, scen_by = None, {}
    valid = set(SCENARIOS) | {SCALED_FIGURE8}
    for item in args.scenario:
        prof, _, name = item.rpartition("=")
        if name not in valid:
            raise UserError(f"unknown scenario '{name}'; available: {sorted(valid)}")
        if prof:
            if prof not in {n for n, _ in profiles}:
                raise UserError(f"--scenario {item}: profile '{prof}' is not in the comparison")
            scen_by[prof] = name
        else:
            scen_all = name
    scenarios = {n: scen_by.get(n, scen_all) for n, _ in profiles if scen_by.get(n, scen_all)}
    sweep = _parse_sweeps(args.sweep, SWEEP_KEYS, UserError)
    if args.scheduler is not None:
        _check_scheduler(args.scheduler, UserError)
    specs = build_specs(laws, profiles, scenarios, args.seeds, args.duration, args.perturb, args.control_dt, sweep)
    try:
        results = run_matrix(specs, jobs=min(args.jobs, len(specs)), stream=sys.stderr, scheduler=args.scheduler)
    except OSError as exc:  # the scheduler is not there (distributed raises OSError on connect timeout)
        raise UserError(f"--scheduler {args.scheduler}: cannot reach the Dask scheduler ({exc})") from None
    files = write_outputs(results, Path(args.out))
    print(Path(files["markdown"]).read_text(), end="")
    print(f"wrote {', '.join(str(p) for p in files.values())}", file=sys.stderr)
    return 0


def _parse_sweeps(items: list[str], keys: dict, user_error) -> dict[str, list[float]]:
    """--sweep KEY=V1,V2,... -> {KEY: [V1, V2, ...]}, each value checked against its range."""
    out: dict[str, list[float]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in keys:
            raise user_error(f"--sweep {item}: expected KEY=V1,V2,... with KEY one of {sorted(keys)}")
        if key in out:
            raise user_error(f"--sweep {key} given twice")
        _, lo, hi = keys[key]
        try:
            vals = [float(v) for v in _csv_list(text)]
        except ValueError:
            raise user_error(f"--sweep {item}: values must be numbers") from None
        if not vals or any(not (lo <= v <= hi) for v in vals):
            raise user_error(f"--sweep {item}: each value must be in [{lo:g}, {hi:g}]")
        out[key] = vals
    return out


def _check_scheduler(address: str, user_error) -> None:
    if not address.startswith("tcp://") or ":" not in address[len("tcp://"):]:
        raise user_error(f"--scheduler {address}: expected tcp://HOST:PORT")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise user_error("--scheduler needs dask.distributed: pip install heliflight[cluster]") from None
