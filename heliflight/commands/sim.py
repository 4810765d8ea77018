"""``heliflight sim``: offline closed-loop simulation of a law on an airframe's plant."""
from __future__ import annotations

import json
from pathlib import Path

from heliflight.cli import UserError


def register(sub) -> None:
    from heliflight.control.registry import FACTORIES
    from heliflight.scenarios import SCENARIOS

    p = sub.add_parser("sim", help="offline closed-loop simulation of a law on a plant (no MAVLink)")
    p.add_argument("--airframe", default="xcell60_wang2019", help="profile name in hardware_profiles/ or a YAML path")
    p.add_argument("--controller", default=["bbs-gpio"], action="append", dest="controllers",
                   help=f"law to fly (repeat to compare): {', '.join(sorted(FACTORIES))}")
    p.add_argument("--scenario", default="wang2019", help=f"one of {', '.join(sorted(SCENARIOS))}")
    p.add_argument("--seed", type=int, default=0, help="seed of the +-10%% parameter perturbation")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    p.add_argument("--control-dt", type=float, default=0.02, help="control period [s] (paper: 0.02)")
    p.add_argument("--plant-dt", type=float, default=0.002, help="RK4 plant step [s]")
    p.add_argument("--wind-m-s", type=float, default=0.0, metavar="V",
                   help="mean horizontal wind [m/s], gusts 0.2 x V per axis (tau 2 s); default 0")
    p.add_argument("--wind-from-deg", type=float, default=0.0, metavar="DEG",
                   help="direction the wind blows from, clockwise from north (default 0: from the north)")
    p.add_argument("--json", metavar="FILE", help="write the metrics as JSON (a list when several laws)")
    p.add_argument("--plot", metavar="FILE.png", help="write paths, errors and disturbance estimates")
    p.add_argument("--record", metavar="FILE", help="write a flight record (one file per law: FILE, FILE.<law>)")
    p.set_defaults(func=run)


def _open_record(path: str, i: int, name: str, profile, scenario, args):
    from heliflight.record_fields import CYCLE_FIELDS
    from heliflight.recorder import RecordWriter

    p = Path(path) if i == 0 else Path(f"{path}.{name}")
    meta = {
        "controller": name, "airframe": profile.name, "mission": scenario.trajectory.name, "source": "sim",
        "scenario": scenario.name, "seed": args.seed, "control_dt_s": args.control_dt,
        "u_min_rad": list(profile.u_min_rad), "u_max_rad": list(profile.u_max_rad),
        "wind_m_s": args.wind_m_s, "wind_from_deg": args.wind_from_deg,
    }
    return RecordWriter(p, CYCLE_FIELDS, meta)


def run(args) -> int:
    from heliflight.metrics import format_table, sim_metrics
    from heliflight.profile import load_profile
    from heliflight.scenarios import make_scenario
    from heliflight.sim import simulate, wind_for
    from sitl.wind import MAX_WIND_M_S

    controllers = args.controllers[1:] if len(args.controllers) > 1 else args.controllers
    if not (0.0005 <= args.control_dt <= 0.1):
        raise UserError(f"--control-dt must be in [0.0005, 0.1] s, got {args.control_dt}")
    if not (1e-5 <= args.plant_dt <= args.control_dt):
        raise UserError(f"--plant-dt must be in [1e-5 s, control dt], got {args.plant_dt}")
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration}")
    if not (0.0 <= args.wind_m_s <= MAX_WIND_M_S):
        raise UserError(f"--wind-m-s must be in [0, {MAX_WIND_M_S:g}] m/s, got {args.wind_m_s}")
    if not (0.0 <= args.wind_from_deg < 360.0):
        raise UserError(f"--wind-from-deg must be in [0, 360) deg, got {args.wind_from_deg}")
    profile = load_profile(args.airframe)
    wind = wind_for(profile, args.wind_m_s, args.wind_from_deg) if args.wind_m_s > 0 else None
    try:
        scenario = make_scenario(args.scenario)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    results, rows = [], []
    for i, name in enumerate(controllers):
        rec = _open_record(args.record, i, name, profile, scenario, args) if args.record else None
        try:
            res = simulate(profile, name, scenario, seed=args.seed, duration_s=args.duration,
                           control_dt_s=args.control_dt, plant_dt_s=args.plant_dt, record=rec, wind=wind)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        finally:
            if rec is not None:
                rec.close()
                print(f"record: {rec.path}")
        results.append(res)
        rows.append(sim_metrics(res))
    print(f"airframe {profile.name}, scenario {scenario.name}, seed {args.seed}, control dt {args.control_dt} s"
          + (f", wind {args.wind_m_s:g} m/s from {args.wind_from_deg:g} deg" if wind is not None else ""))
    print(format_table(rows))
    for r in rows:
        speed = r["duration_s"] / r["wall_time_s"] if r["wall_time_s"] > 0 else float("inf")
        print(f"{r['controller']}: {r['duration_s']:.1f} s simulated in {r['wall_time_s']:.2f} s ({speed:.0f}x real time)"
              + ("  DIVERGED" if r["diverged"] else ""))
    if args.json:
        Path(args.json).write_text(json.dumps(rows[0] if len(rows) == 1 else rows, indent=2))
    if args.plot:
        from heliflight.plots import plot_results

        print(f"plot: {plot_results(results, args.plot)}")
    return 1 if any(r["diverged"] for r in rows) else 0
