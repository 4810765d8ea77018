"""``heliflight identify LOG... --base PROFILE --out NEW.yaml``: fit the helicopter and its autopilot."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

from heliflight.cli import UserError
from heliflight.identify.data import AXES

ALL_AXES = (*AXES, "heave")


def register(sub) -> None:
    p = sub.add_parser("identify", help="identify the rate loop, heave and A/B from flight logs into a new profile",
                       description="Fit the autopilot's closed rate loop (rates output), heave (Zw, Zcol, hover "
                                   "collective) and, from servo-level records, the seed-000 A and B; write a "
                                   "profile with provenance and an HTML report.")
    p.add_argument("logs", nargs="*", metavar="LOG", help="heliflight records (.hfr), DataFlash .bin, tlog or ULog")
    p.add_argument("--base", required=True, metavar="PROFILE", help="profile whose values stay where nothing is identified")
    p.add_argument("--out", required=True, metavar="NEW.yaml", help="the identified profile to write")
    p.add_argument("--output", choices=("rates", "actuators"), default="rates",
                   help="the output the logs were flown with (rates: rate-loop fit; actuators: A, B)")
    p.add_argument("--axes", default=",".join(ALL_AXES), help=f"comma list among {','.join(ALL_AXES)}")
    p.add_argument("--order", type=int, choices=(1, 2), default=2, help="rate-loop model order (default 2)")
    p.add_argument("--name", help="profile name (default: the --out file stem)")
    p.add_argument("--mass-kg", type=float, help="the helicopter's mass, if known (not identifiable from these data)")
    p.add_argument("--report", metavar="DIR", help="write plots and index.html here")
    p.add_argument("--allow-unvalidated", action="store_true",
                   help="write a rate loop fitted on a log's only manoeuvre of that axis (no validation VAF)")
    p.add_argument("--predict", action="store_true",
                   help="no logs: predict the autopilot's rate loop from the --base profile's model and the autopilot's "
                        "parameters (--autopilot-params / --connect), for the first identification flight")
    p.add_argument("--autopilot-params", action="append", default=[], metavar="F.parm",
                   help="with --predict: parameter files (NAME VALUE lines; later files win), e.g. the firmware's "
                        "defaults and `setup --write-parm`'s file")
    p.add_argument("--connect", default=None, metavar="CONN",
                   help="with --predict: read the parameters from the autopilot (after the files)")
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                   help="with --predict: the setpoint rate `fly --rate` will use (default 100)")
    p.set_defaults(func=run)


def run(args) -> int:
    import yaml

    from heliflight.analysis.readers import LogFormatError, load_log
    from heliflight.identify.data import extract
    from heliflight.identify.profile_out import build_profile
    from heliflight.identify.run import identify_logs
    from heliflight.mixing import ActuatorMap
    from heliflight.profile import load_profile, resolve_profile_path

    axes = tuple(a.strip() for a in args.axes.split(",") if a.strip())
    bad = [a for a in axes if a not in ALL_AXES]
    if bad or not axes:
        raise UserError(f"--axes: unknown axis '{bad[0] if bad else ''}'; allowed: {','.join(ALL_AXES)}")
    if args.mass_kg is not None and not 0.1 <= args.mass_kg <= 500:
        raise UserError(f"--mass-kg: {args.mass_kg} is outside 0.1..500 kg")
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise UserError(f"--out: {out} must end in .yaml")
    base = load_profile(args.base)
    base_path = resolve_profile_path(args.base)
    base_raw = yaml.safe_load(base_path.read_text())
    if args.predict:
        return _run_predict(args, base, base_raw, out)
    if not args.logs:
        raise UserError("give the flight logs to identify from, or --predict (no logs) for a first-flight profile")
    amap = ActuatorMap.from_profile(base) if base.actuators is not None else None
    data = []
    for path in args.logs:
        try:
            log = load_log(path)
        except LogFormatError as exc:
            raise UserError(str(exc)) from None
        if log.problem:
            print(f"identify: {log.recovered_message()}", file=sys.stderr)
        data.append(extract(log, amap, args.output))
    from heliflight.identify.plausible import min_delay_s, problems

    prior = base.gains("rateloop").delay_s if "rateloop" in base.controllers else None
    servo_delay_s = float(base.sitl.get("servo_delay_s", 0.005))
    ident = identify_logs(data, output=args.output, axes=axes, order=args.order, prior_delay_s=prior,
                          min_delay_s=min_delay_s(servo_delay_s))
    found = [a for a, r in ident.axes.items() if r.fit is not None]
    if not found and not (ident.heave and ident.heave.fit) and not (ident.angular and ident.angular.fit):
        why = "; ".join(filter(None, [r.problem for r in ident.axes.values()]
                               + [ident.heave.problem if ident.heave else None]
                               + [ident.angular.problem if ident.angular else None]))
        raise UserError(f"nothing could be identified from {', '.join(args.logs)}: {why}")
    bad = problems(ident, servo_delay_s, args.allow_unvalidated)
    if bad:
        raise UserError(f"not written: {out}: " + "; ".join(bad))
    new, prov = build_profile(ident, base_raw, base.name, name=args.name or out.stem, mass_kg=args.mass_kg)
    side = _write(args, new, prov, out, "identified")
    for axis, r in ident.axes.items():
        print(_fit_line(f"{axis:5s} rate loop", r, "", 3))
    if ident.heave is not None:
        h = ident.heave.fit
        print("heave: " + (f"Zw {h.z_w_1_s:.3f} 1/s  Zc {h.z_c_m_s2:.2f} m/s^2/unit  hover collective "
                           f"{h.hover_collective:.3f}  delay {1000 * h.delay_s:.0f} ms  VAF {h.vaf_pct:.1f} %"
                           if h else f"not identified ({ident.heave.problem})"))
    if ident.angular is not None:
        a = ident.angular.fit
        if a is None:
            print(f"A, B: not identified ({ident.angular.problem})")
        for axis, r in ident.angular.axes.items() if a is not None else ():
            print(_fit_line(f"{axis:5s} servo -> rate", r, " rad/s per rad", 2))
        if a is not None:
            fmt = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
            print(f"A, B (eq. 6, first-order equivalent): A diag [{', '.join(map(fmt, a.a_diag_1_s()))}] 1/s, "
                  f"B [{', '.join(map(fmt, a.b_1_s2()))}] 1/s^2 (p<-dlat, q<-dlon, r<-dped); "
                  f"servo delay {1000 * a.delay_s():.0f} ms")
    print(f"wrote {out} and {side}")
    if args.report:
        from heliflight.identify.report import write_report
        print(f"report {write_report(ident, Path(args.report), out)}")
    return 0


def read_parm_file(path: str) -> dict[str, float]:
    """``NAME VALUE`` lines (``#`` comments; Mission Planner's ``NAME,VALUE`` too) -> values."""
    from heliflight.cli import UserError

    out: dict[str, float] = {}
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise UserError(f"--autopilot-params {path}: {exc.strerror or exc}") from None
    for n, line in enumerate(text.splitlines(), 1):
        parts = line.split("#")[0].replace(",", " ").split()
        if not parts:
            continue
        try:
            out[parts[0]] = float(parts[1])
        except (IndexError, ValueError):
            raise UserError(f"--autopilot-params {path}:{n}: expected 'NAME VALUE', got {line.strip()!r}") from None
    return out


def _run_predict(args, base, base_raw, out: Path) -> int:
    """``identify --predict``: a first-flight profile whose rate loop is predicted, not identified."""
    from heliflight.cli import UserError
    from heliflight.identify.predict import first_flight, param_names
    from heliflight.identify.profile_out import build_profile

    if args.logs:
        raise UserError("--predict takes no logs (it predicts before the first flight); drop the logs or --predict")
    if not args.autopilot_params and args.connect is None:
        raise UserError("--predict needs the autopilot's parameters: --autopilot-params F.parm and/or --connect CONN")
    if not 10.0 <= args.rate <= 1000.0:
        raise UserError(f"--rate {args.rate}: allowed 10..1000 Hz")
    params: dict[str, float] = {}
    for f in args.autopilot_params:
        params.update(read_parm_file(f))
    sources = list(args.autopilot_params)
    if args.connect is not None:
        from heliflight.bridge.link import Link, LinkError
        from heliflight.bridge.setup import Session

        try:
            link = Link(args.connect)
            s = Session(link, log=lambda _t: None)
            if s.wait_heartbeat() is None:
                raise UserError(f"--connect {args.connect}: no heartbeat from an autopilot in 10 s")
            params.update(s.read_params(param_names()))
            link.close()
        except LinkError as exc:
            raise UserError(f"--connect {args.connect}: {exc}") from None
        sources.append(args.connect)
    if base.actuators is None:
        raise UserError(f"{base.source_path}: --predict needs the profile's 'actuators' section")
    ident = first_flight(base, params, ", ".join(sources), args.rate)
    new, prov = build_profile(ident, base_raw, base.name, name=args.name or out.stem, mass_kg=args.mass_kg)
    for p in prov:
        if str(p.get("log", "")).startswith("predicted"):
            p["status"] = "predicted"
    new["description"] = (f"first-flight profile of {base.name}: rate loop predicted by `heliflight identify --predict` "
                          f"(heliflight/identify/predict.py) from {', '.join(sources)}; fly the identification mission, "
                          "then identify from its log")
    side = _write(args, new, prov, out, "predicted")
    for axis, r in ident.axes.items():
        f = r.fit
        print(f"{axis:5s} rate loop (predicted): K {f.gain:.3f}  wn {f.wn_rad_s:.2f} rad/s  zeta {f.zeta:.3f}  "
              f"delay {1000 * f.delay_s:.0f} ms")
    print(f"wrote {out} and {side}")
    return 0


def _write(args, new: dict, prov: list[dict], out: Path, what: str) -> Path:
    """Write the profile and its provenance; the written profile must load (one line if not)."""
    from heliflight.identify.profile_out import write_profile
    from heliflight.profile import load_profile

    cmdline = "heliflight identify " + " ".join(shlex.quote(a) for a in _argv(args))
    out.parent.mkdir(parents=True, exist_ok=True)
    side = write_profile(new, prov, out, cmdline)
    try:
        load_profile(out)
    except Exception as exc:  # noqa: BLE001 - the written profile must load; say so in one line
        raise UserError(f"--out: the {what} profile {out} does not load: {exc}") from None
    return side


def _argv(args) -> list[str]:
    """The command line that reproduces this run (for the profile's provenance header)."""
    out = [*args.logs, "--base", args.base, "--out", args.out]
    if args.predict:
        out += ["--predict"] + [a for f in args.autopilot_params for a in ("--autopilot-params", f)]
        out += ["--connect", args.connect] if args.connect else []
        out += ["--rate", f"{args.rate:g}"] if args.rate != 100.0 else []
    if args.output != "rates":
        out += ["--output", args.output]
    if args.axes != ",".join(ALL_AXES):
        out += ["--axes", args.axes]
    if args.order != 2:
        out += ["--order", str(args.order)]
    if args.name:
        out += ["--name", args.name]
    if args.mass_kg is not None:
        out += ["--mass-kg", f"{args.mass_kg:g}"]
    if args.allow_unvalidated:
        out += ["--allow-unvalidated"]
    return out


def _fit_line(label: str, r, gain_unit: str, digits: int) -> str:
    """One fitted axis's line: gain, wn, zeta, delay, VAF and the validation VAF (or why not fitted)."""
    f = r.fit
    if f is None:
        return f"{label}: not identified ({r.problem})"
    vv = r.validation_vaf_pct
    return (f"{label}: K {f.gain:.{digits}f}{gain_unit}  wn {f.wn_rad_s:.{digits - 1}f} rad/s  zeta {f.zeta:.3f}  "
            f"delay {1000 * f.delay_s:.0f} ms  VAF {f.vaf_pct:.1f} %"
            + (f"  validation VAF {vv:.1f} % ({len(r.validations)} manoeuvres)" if vv is not None else
               "  (no other manoeuvre to validate on)"))
