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
    p.add_argument("logs", nargs="+", metavar="LOG", help="heliflight records (.hfr), DataFlash .bin, tlog or ULog")
    p.add_argument("--base", required=True, metavar="PROFILE", help="profile whose values stay where nothing is identified")
    p.add_argument("--out", required=True, metavar="NEW.yaml", help="the identified profile to write")
    p.add_argument("--output", choices=("rates", "actuators"), default="rates",
                   help="the output the logs were flown with (rates: rate-loop fit; actuators: A, B)")
    p.add_argument("--axes", default=",".join(ALL_AXES), help=f"comma list among {','.join(ALL_AXES)}")
    p.add_argument("--order", type=int, choices=(1, 2), default=2, help="rate-loop model order (default 2)")
    p.add_argument("--name", help="profile name (default: the --out file stem)")
    p.add_argument("--mass-kg", type=float, help="the helicopter's mass, if known (not identifiable from these data)")
    p.add_argument("--report", metavar="DIR", help="write plots and index.html here")
    p.set_defaults(func=run)


def run(args) -> int:
    import yaml

    from heliflight.analysis.readers import LogFormatError, load_log
    from heliflight.identify.data import extract
    from heliflight.identify.profile_out import build_profile, write_profile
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
    ident = identify_logs(data, output=args.output, axes=axes, order=args.order)
    found = [a for a, r in ident.axes.items() if r.fit is not None]
    if not found and not (ident.heave and ident.heave.fit) and not (ident.angular and ident.angular.fit):
        why = "; ".join(filter(None, [r.problem for r in ident.axes.values()]
                               + [ident.heave.problem if ident.heave else None]
                               + [ident.angular.problem if ident.angular else None]))
        raise UserError(f"nothing could be identified from {', '.join(args.logs)}: {why}")
    new, prov = build_profile(ident, base_raw, base.name, name=args.name or out.stem, mass_kg=args.mass_kg)
    cmdline = "heliflight identify " + " ".join(shlex.quote(a) for a in _argv(args))
    out.parent.mkdir(parents=True, exist_ok=True)
    side = write_profile(new, prov, out, cmdline)
    try:
        load_profile(out)
    except Exception as exc:  # noqa: BLE001 - the written profile must load; say so in one line
        raise UserError(f"--out: the identified profile {out} does not load: {exc}") from None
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


def _argv(args) -> list[str]:
    """The command line that reproduces this run (for the profile's provenance header)."""
    out = [*args.logs, "--base", args.base, "--out", args.out]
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
