"""An owner's whole pipeline on the real firmware flying our physics of one airframe, nothing tuned:

    python tools/firmware_json_pipeline.py --airframe trex250_ppc [--wind-m-s 5] [--out DIR] [--json F]

1. ``heliflight setup --profile A --write-parm A.parm`` (the firmware boots with it)
2. ``heliflight identify --predict --base A --autopilot-params copter-heli.parm --autopilot-params A.parm``
   (the first-flight profile: the rate loop predicted from the model and the autopilot's parameters)
3. identification flight (``--mission identify --controller rateloop``, rates output) with it
4. ``heliflight identify id.hfr --base first.yaml --out ident.yaml``
5. 60 s hover and the figure eight with the identified profile (rates output, its default law), and
   the figure eight by ArduPilot's own GUIDED position controller (``--output position``)

``--airframe builtin --base P [--param 'ATC_RAT_RLL_P 0.03' ...]``: the same on the firmware's own
helicopter (SIM_Helicopter), retuned by the parameters, P the owner's profile of it.

Each flight is a cold boot (tools/firmware_json_flight.py). Prints and writes a JSON summary.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parent))
from firmware_json_flight import ROOT, fly  # noqa: E402


def _hf(*args: str) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "heliflight", *args], capture_output=True, text=True, timeout=900, cwd=ROOT)
    if r.returncode:
        raise RuntimeError(f"heliflight {' '.join(args)}: exit {r.returncode}\n{r.stdout[-3000:]}{r.stderr[-3000:]}")
    return r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--airframe", required=True, help="a profile of our physics, or builtin (the firmware's own "
                                                      "helicopter; then --base)")
    ap.add_argument("--base", default=None, help="builtin: the owner's profile of it (model for --predict)")
    ap.add_argument("--param", action="append", default=[], metavar="'NAME VALUE'",
                    help="more firmware parameters on every boot (e.g. a rate-loop retune); repeatable")
    ap.add_argument("--wind-m-s", type=float, default=0.0)
    ap.add_argument("--wind-from-deg", type=float, default=90.0)
    ap.add_argument("--mass-kg", type=float, default=None, help="given to identify (default: the profile's)")
    ap.add_argument("--instance", type=int, default=30)
    ap.add_argument("--speedup", type=float, default=1.0,
                    help="the firmware's SIM_SPEEDUP (default 1: the law at its rate; at 4 this 2-core host kept it at 25-45 Hz)")
    ap.add_argument("--out", default=None, metavar="DIR")
    ap.add_argument("--json", default=None, metavar="F")
    a = ap.parse_args()
    out = Path(a.out or f"pipeline-{a.airframe}")
    out.mkdir(parents=True, exist_ok=True)
    fw_dir = Path(os.environ.get("HELIFLIGHT_ARDUPILOT_SITL", ROOT.parent / "shared" / "ardupilot-sitl"))
    builtin = a.airframe == "builtin"
    base = a.base if builtin else a.airframe
    if builtin and not base:
        raise SystemExit("--airframe builtin needs --base PROFILE")
    parm = out / f"{a.airframe}.parm"
    if builtin:
        parm.write_text("".join(f"{p}\n" for p in a.param))
    else:
        _hf("setup", "--profile", a.airframe, "--write-parm", str(parm))
        extra = out / "extra.parm"
        extra.write_text("".join(f"{p}\n" for p in a.param))
    first, ident = out / "first.yaml", out / "ident.yaml"
    files = [str(fw_dir / "copter-heli.parm"), str(parm)] + ([] if builtin else [str(extra)])
    print(_hf("identify", "--predict", "--base", base, *[x for f in files for x in ("--autopilot-params", f)],
              "--out", str(first)).stdout, end="")

    def flight(name: str, **kw) -> dict:
        d = dict(airframe=a.airframe, profile=None, mission="hover", duration=None, output="rates", controller=None,
                 wind_m_s=a.wind_m_s, wind_from_deg=a.wind_from_deg, seed=0, speedup=a.speedup, instance=a.instance,
                 param=list(a.param))
        d.update(kw)
        (out / name).mkdir(parents=True, exist_ok=True)
        res = fly(SimpleNamespace(**d), (out / name).resolve())
        print(json.dumps({name: {k: res.get(k) for k in ("outcome", "metrics", "loop_rate_autopilot_clock_hz")}}), flush=True)
        if res["fly_rc"] != 0:
            raise RuntimeError(f"{name}: {res['outcome']}")
        return res

    results = {"identify_flight": flight("identify_flight", profile=str(first.resolve()), mission="identify",
                                         controller="rateloop")}
    mass = ["--mass-kg", f"{a.mass_kg:g}"] if a.mass_kg else []
    print(_hf("identify", str(out / "identify_flight" / "identify.hfr"), "--base", str(first), "--out", str(ident),
              "--name", f"{a.airframe}_ident", *mass).stdout, end="")
    results["hover"] = flight("hover", profile=str(ident.resolve()), duration=60)
    results["figure8"] = flight("figure8", profile=str(ident.resolve()), mission="figure8")
    results["figure8_ardupilot"] = flight("figure8_ardupilot", mission="figure8", output="position",
                                          profile=base if builtin else None)
    law, apm = (results[k]["metrics"]["rms_error_3d_m"] for k in ("figure8", "figure8_ardupilot"))
    summary = {"airframe": a.airframe, "wind_m_s": a.wind_m_s, "hover_3d_m": results["hover"]["metrics"]["rms_error_3d_m"],
               "figure8_3d_m": law, "figure8_ardupilot_3d_m": apm, "ratio": law / apm, "dir": str(out)}
    print(json.dumps(summary))
    if a.json:
        Path(a.json).write_text(json.dumps({"summary": summary, "flights": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
