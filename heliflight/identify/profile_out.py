"""The identified profile: the base profile's YAML with the fitted values in, plus provenance.

The profile loader rejects unknown keys, so provenance cannot live in the profile's mapping: it is
written twice, as a comment block at the top of the profile (one line per value: identified from
which log and window, VAF, 1-sigma error; or kept from the base) and as a machine-readable sidecar
``NEW.provenance.json``. The closed rate loop goes into ``controllers.rateloop`` (the model knowledge
of ``heliflight.control.rateloop``) and, as an equivalent first-order lag, into the
``rate_loop_tau_s`` of the seed-002 laws when the base has them.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import yaml

from heliflight.identify.data import AXES
from heliflight.identify.run import Identification


def _conf(rel: float, vaf: float) -> str:
    """A word for the confidence: high (VAF >= 90 %, 1-sigma <= 5 %), medium (>= 75 %, <= 15 %), low."""
    if vaf >= 90 and rel <= 0.05:
        return "high"
    if vaf >= 75 and rel <= 0.15:
        return "medium"
    return "low"


def _rel(err: float, v: float) -> float:
    return abs(err / v) if v and math.isfinite(err) else math.inf


def build_profile(ident: Identification, base_raw: dict, base_name: str, *, name: str,
                  mass_kg: float | None = None) -> tuple[dict, list[dict]]:
    """New profile mapping and its provenance entries (key, value, source, window, vaf, stderr, confidence)."""
    new = copy.deepcopy(base_raw)
    new["name"] = name
    new["description"] = f"identified by `heliflight identify` from {', '.join(ident.logs)} (base {base_name})"
    prov: list[dict] = []

    def note(path: str, value, source: str, window, vaf: float, err, conf: str) -> None:
        prov.append({"key": path, "value": value, "status": "identified", "log": source,
                     "window_s": [round(float(w), 3) for w in window], "vaf_pct": round(float(vaf), 2),
                     "stderr": err, "confidence": conf})

    def put(path: str, value, *rest) -> None:
        node = new
        keys = path.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
        note(path, value, *rest)

    phys_key = "physics" if base_raw.get("model") == "wang2019" else "linear_model"
    phys = new.get(phys_key)
    if mass_kg is not None and phys is not None:
        phys["mass_kg"] = float(mass_kg)
        prov.append({"key": f"{phys_key}.mass_kg", "value": float(mass_kg), "status": "given (--mass-kg)"})
    h = ident.heave.fit if ident.heave else None
    act = new.get("actuators")
    if h is not None and act is not None and phys is not None:
        cmin, cmax = float(act["collective_deg"]["min"]), float(act["collective_deg"]["max"])
        rad_per_unit = math.radians(cmax - cmin)
        z_col = h.z_c_m_s2 / rad_per_unit
        trim = cmin + h.hover_collective * (cmax - cmin)
        w = h.window_s
        put(f"{phys_key}.z_w_1_s", round(h.z_w_1_s, 4), ident.heave.source, w, h.vaf_pct,
            round(h.stderr.get("z_w_1_s", math.nan), 4), _conf(_rel(h.stderr.get("z_w_1_s", math.nan), h.z_w_1_s), h.vaf_pct))
        put(f"{phys_key}.z_col_m_rad_s2", round(z_col, 3), ident.heave.source, w, h.vaf_pct,
            round(h.stderr.get("z_c_m_s2", math.nan) / rad_per_unit, 3),
            _conf(_rel(h.stderr.get("z_c_m_s2", math.nan), h.z_c_m_s2), h.vaf_pct))
        put("actuators.collective_deg.trim", round(trim, 3), ident.heave.source, w, h.vaf_pct,
            round(h.stderr.get("hover_collective", math.nan) * (cmax - cmin), 4),
            _conf(_rel(h.stderr.get("hover_collective", math.nan), h.hover_collective), h.vaf_pct))
    a = ident.angular.fit if ident.angular else None
    if a is not None and phys is not None:
        _servo_level(ident, a, phys_key, new, prov, note)
    fits = {ax: ident.axes[ax].fit for ax in AXES if ax in ident.axes and ident.axes[ax].fit is not None}
    if fits:
        ctrl = new.setdefault("controllers", {})
        rl = ctrl.setdefault("rateloop", {"law": "bbs-do"})
        for key in ("servo_gain_rad_s_per_rad", "servo_bias_rad_s"):  # a base's servo-level loop: not this one
            if rl.pop(key, None) is not None:
                prov.append({"key": f"controllers.rateloop.{key}", "status": "removed",
                             "why": "the rate loop written here is the body-rate (rates output) loop"})
        defaults = {"gain": 1.0, "wn_rad_s": 30.0, "zeta": 0.7, "delay_s": 0.05}
        for key in defaults:
            vals = [defaults[key]] * 3
            for i, ax in enumerate(AXES):
                if ax in fits:
                    vals[i] = round(float(getattr(fits[ax], key)), 4)
            rl[key] = vals
        _design_values(new, rl, prov)
        new["default_controller"] = "rateloop"
        prov.append({"key": "default_controller", "value": "rateloop", "status": "derived",
                     "derived_from": "a rate loop was identified: rates output flies the rateloop wrapper"})
        for i, ax in enumerate(AXES):
            f = fits.get(ax)
            vval = ident.axes[ax].validation_vaf_pct if ax in ident.axes else None
            if f is None:
                prov.append({"key": f"controllers.rateloop.*[{i}]", "status": "default (not identified)",
                             "why": ident.axes[ax].problem if ax in ident.axes else "axis not requested"})
                continue
            for key in defaults:
                err = f.stderr.get(key if key != "delay_s" else "delay_s", math.nan)
                note(f"controllers.rateloop.{key}[{i}]", round(float(getattr(f, key)), 4), ident.axes[ax].source,
                    f.window_s, f.vaf_pct, round(float(err), 4),
                    _conf(_rel(err, getattr(f, key)) if key != "delay_s" else 0.0, f.vaf_pct))
            prov[-1]["validation_vaf_pct"] = None if vval is None else round(vval, 2)
        from heliflight.control.rateloop import ESO_SEPARATION, PROFILE_PHASE_MARGIN_DEG, max_attitude_gain, max_eso_bandwidth

        for law in ("bbs-do", "bbs-gpio"):  # bandwidth separation against the identified loop
            if law in ctrl and "k_r1" in ctrl[law]:
                k = [float(v) for v in ctrl[law]["k_r1"]]
                for i, ax in enumerate(AXES[:2]):
                    if ax in fits:
                        f = fits[ax]
                        k_max = math.floor(10 * max_attitude_gain(f.wn_rad_s, f.zeta, f.delay_s)) / 10
                        k[i] = min(k[i], k_max)
                ctrl[law]["k_r1"] = k
                prov.append({"key": f"controllers.{law}.k_r1", "value": k, "status": "derived",
                             "derived_from": f"<= the largest attitude gain with {PROFILE_PHASE_MARGIN_DEG:g} deg "
                                             "phase margin around the identified roll/pitch rate loop"})
        k_rp = [math.floor(10 * max_attitude_gain(fits[ax].wn_rad_s, fits[ax].zeta, fits[ax].delay_s)) / 10
                for ax in AXES[:2] if ax in fits]
        if k_rp:  # the other laws' attitude gain (rate command per rad of attitude error), the same rule
            for law, key in (("zouhuo", "c_r"), ("ppc", "k_zeta_1_s")):
                if law not in ctrl or key not in ctrl[law]:
                    continue
                v, k_max = ctrl[law][key], min(k_rp)  # one limit: the laws mix roll and pitch in their errors
                ctrl[law][key] = [min(float(x), k_max) for x in v] if isinstance(v, list) else min(float(v), k_max)
                prov.append({"key": f"controllers.{law}.{key}", "value": ctrl[law][key], "status": "derived",
                             "derived_from": f"the attitude gain <= the largest with {PROFILE_PHASE_MARGIN_DEG:g} deg "
                                             "phase margin around the identified roll/pitch rate loop (as k_r1)"})
            for law in ("aflc", "aadrc"):
                if law in ctrl and "translation_poles_1_s" in ctrl[law]:
                    prov.append({"key": f"controllers.{law}.translation_poles_1_s", "status": "from base (no rule)",
                                 "why": "the chain's attitude gain (about -sum of the poles) is not the whole story: "
                                        "AFLC hovered the firmware at 20 1/s, AADRC oscillated at 16 (its ESO's lag); "
                                        "no rule from the identified loop is validated (docs/identify.md)"})
        for law in ("aflc", "aadrc"):
            if law in ctrl:
                taus = list(ctrl[law].get("rate_loop_tau_s", [0.04, 0.04, 0.08]))
                for i, ax in enumerate(AXES):
                    if ax in fits:
                        taus[i] = round(min(1.0, fits[ax].lag_s), 4)
                ctrl[law]["rate_loop_tau_s"] = taus
                prov.append({"key": f"controllers.{law}.rate_loop_tau_s", "value": taus, "status": "identified",
                             "derived_from": "controllers.rateloop: delay_s + 2 zeta / wn per axis"})
        if "aadrc" in ctrl:  # the ESOs below the shaped loop (rateloop part 8)
            for key, lim in zip(("eso_bandwidth_pos_rad_s", "eso_bandwidth_yaw_rad_s"), max_eso_bandwidth(rl["wn_rad_s"])):
                if key in ctrl["aadrc"] and float(ctrl["aadrc"][key]) > lim:
                    ctrl["aadrc"][key] = math.floor(lim)
                    prov.append({"key": f"controllers.aadrc.{key}", "value": ctrl["aadrc"][key], "status": "derived",
                                 "derived_from": f"<= {ESO_SEPARATION:g} x the identified rate loop's natural frequency"})
    if h is not None:
        _heave_gains(new, h.delay_s, prov)
    touched = {p["key"].split("[")[0] for p in prov}
    for sect in (phys_key,):
        for k in (new.get(sect) or {}):
            if f"{sect}.{k}" not in touched:
                prov.append({"key": f"{sect}.{k}", "status": f"from base {base_name} (not identified)",
                             "why": _why_not_identified(k, ident)})
    return new, prov


def _why_not_identified(key: str, ident) -> str:
    """Why a physics value stays the base's (the provenance says it, not only that it does)."""
    if key == "gravity_m_s2":
        return "a constant of the site, not fitted"
    if key == "inertia_kg_m2":
        return ("not observable from these logs: the fits see rate per unit of input (B = torque / inertia), never "
                "torque and inertia apart")
    if key == "mass_kg":
        return "not observable from these logs (heave gives Zcol = thrust per collective / mass): give --mass-kg"
    if ident.output == "rates":
        return ("rates output: the logs measure the autopilot's closed rate loop, not the airframe's own A, B "
                "(identify --output actuators on servo-level data, e.g. the same flight's DataFlash RCOU)")
    return "no manoeuvre of that axis with servo outputs in the logs"


def _design_values(new: dict, rl: dict, prov: list[dict]) -> None:
    """The wrapper's rate limit, smoother and bias filters by the rules of heliflight/identify/design.py."""
    from heliflight.identify import design

    env_rate = float((new.get("envelope") or {}).get("max_rate_rad_s", 3.0))
    law_gains = (new.get("controllers") or {}).get(rl.get("law", "bbs-do")) or {}
    k_p1 = law_gains.get("k_p1")
    rl["rate_max_rad_s"] = design.rate_max_rad_s(env_rate)
    rl["ref_smooth_rad_s"] = design.ref_smooth_rad_s(rl["wn_rad_s"])
    rl["acc_bias_tau_s"] = design.acc_bias_tau_s(rl["ref_smooth_rad_s"])
    rules = {"rate_max_rad_s": f"envelope.max_rate_rad_s {env_rate:g} / (3, 3, 2)",
             "ref_smooth_rad_s": f"{design.SMOOTH_SEPARATION:g} x the slower roll/pitch wn_rad_s",
             "acc_bias_tau_s": "4 / ref_smooth_rad_s"}
    if k_p1 is not None:
        rl["vel_bias_bw_rad_s"] = design.vel_bias_bw_rad_s(k_p1)
        rules["vel_bias_bw_rad_s"] = f"min(controllers.{rl.get('law', 'bbs-do')}.k_p1) / {design.VEL_BIAS_SEPARATION:g}"
    else:
        rl.setdefault("vel_bias_bw_rad_s", 0.3)
        rules["vel_bias_bw_rad_s"] = "the wrapped law has no position gain k_p1: 0.3 rad/s (a design value)"
    for key, rule in rules.items():
        prov.append({"key": f"controllers.rateloop.{key}", "value": rl[key], "status": "derived",
                     "derived_from": f"{rule} (heliflight/identify/design.py)"})


def _heave_gains(new: dict, delay_s: float, prov: list[dict]) -> None:
    """The BBS laws' heave gains from the identified heave delay (heliflight/identify/design.py)."""
    from heliflight.identify import design

    k_z, k_w = design.heave_gains(delay_s)
    for law in ("bbs-do", "bbs-gpio"):
        g = (new.get("controllers") or {}).get(law)
        if not g or "k_z" not in g:
            continue
        g["k_z"], g["k_w"] = k_z, k_w
        rl = (new.get("controllers") or {}).get("rateloop")
        if rl is not None and law == rl.get("law", "bbs-do"):
            rl["ref_smooth_z_rad_s"] = k_w
            prov.append({"key": "controllers.rateloop.ref_smooth_z_rad_s", "value": k_w, "status": "derived",
                         "derived_from": f"= controllers.{law}.k_w: the vertical reference smoothed at the heave "
                                         "loop's inner bandwidth (heliflight/identify/design.py)"})
        keys = ["k_z", "k_w"]
        if law == "bbs-do" and "do_lambda" in g:
            g["do_lambda"] = [round(k_w / 2.0, 2), *list(g["do_lambda"])[1:]]
            keys.append("do_lambda[0]")
        for key in keys:
            prov.append({"key": f"controllers.{law}.{key}", "value": g[key.split("[")[0]], "status": "derived",
                         "derived_from": f"heave delay {1000 * delay_s:.0f} ms, {design.HEAVE_PHASE_MARGIN_DEG:g} deg "
                                         "phase margin: k_w = (90 - PM) deg / T, k_z = k_w / 2, DO = k_w / 2 "
                                         "(heliflight/identify/design.py)"})


def _servo_level(ident: Identification, a, phys_key: str, new: dict, prov: list[dict], note) -> None:
    """The diagonal of A and the driving entry of B per identified axis (eq. 6 structure); the
    rest of A and B stays the base's. The servo delay and each axis' second-order fit go to the
    provenance (the seed-000 model has no delay)."""
    from heliflight.identify.fit import SERVO_OF_AXIS

    phys = new[phys_key]
    am = [list(map(float, row)) for row in phys["a_matrix_1_s"]]
    bm = [list(map(float, row)) for row in phys["b_matrix_1_s2"]]
    for i, ax in enumerate(AXES):
        r = ident.angular.axes.get(ax)
        f = r.fit if r is not None else None
        if f is None:
            prov.append({"key": f"{phys_key}.a_matrix_1_s[{i}][{i}]", "status": "from base (not identified)",
                         "why": r.problem if r is not None else "axis not requested"})
            continue
        j = SERVO_OF_AXIS[i]
        am[i][i] = round(-1.0 / f.tau_s, 3)
        bm[i][j] = round(f.gain / f.tau_s, 2)
        vv = r.validation_vaf_pct
        se = f.stderr
        rel_tau = (_rel(se.get("tau_s", math.nan), f.tau_s) if f.order == 1 else
                   math.hypot(_rel(se.get("zeta", math.nan), f.zeta), _rel(se.get("wn_rad_s", math.nan), f.wn_rad_s)))
        rel_b = math.hypot(_rel(se.get("gain", math.nan), f.gain), rel_tau)
        conf = _conf(max(rel_tau, rel_b), f.vaf_pct)
        common = {"servo_to_rate": {"gain_rad_s_per_rad": round(f.gain, 3), "wn_rad_s": round(f.wn_rad_s, 2),
                                    "zeta": round(f.zeta, 3), "tau_s": round(f.tau_s, 4),
                                    "delay_s": round(f.delay_s, 3), "bias_rad_s": round(f.bias_rad_s, 4),
                                    "order": f.order},
                  "validation_vaf_pct": None if vv is None else round(vv, 2)}
        note(f"{phys_key}.a_matrix_1_s[{i}][{i}]", am[i][i], r.source, f.window_s, f.vaf_pct,
             round(abs(am[i][i]) * rel_tau, 3), conf)
        prov[-1].update(common)
        note(f"{phys_key}.b_matrix_1_s2[{i}][{j}]", bm[i][j], r.source, f.window_s, f.vaf_pct,
             round(abs(bm[i][j]) * rel_b, 2), conf)
        prov[-1].update(common)
        if ax == "yaw" and "actuators" in new:  # the hover's tail pitch: zero yaw rate at dped = 0
            tail = new["actuators"]["tail_deg"]
            tail["trim"] = round(float(tail["trim"]) - math.degrees(f.bias_rad_s / f.gain), 3)
            note("actuators.tail_deg.trim", tail["trim"], r.source, f.window_s, f.vaf_pct,
                 round(math.degrees(se.get("bias", math.nan) / abs(f.gain)), 3), conf)
    phys["a_matrix_1_s"], phys["b_matrix_1_s2"] = am, bm
    _servo_rateloop(ident, new, prov)
    d = a.delay_s()
    prov.append({"key": "servo_delay_s", "value": round(d, 3), "status": "identified (not a profile key)",
                 "derived_from": "the largest per-axis delay of the servo -> rate fits"})


def _servo_rateloop(ident: Identification, new: dict, prov: list[dict]) -> None:
    """The servo -> rate fits as the rateloop wrapper's loop at servo level (rateloop.py part 7):
    gain 1, the fits' wn, zeta, delay, and the static gain and bias that turn a rate into a servo.
    Where an axis was not fitted: the base's rateloop values, or the fit is not usable (no law)."""
    fits = {ax: r.fit for ax, r in ident.angular.axes.items() if r.fit is not None}
    if set(fits) != set(AXES):
        prov.append({"key": "controllers.rateloop.servo_gain_rad_s_per_rad", "status": "not written",
                     "why": "servo level needs all of roll, pitch and yaw identified"})
        return
    ctrl = new.setdefault("controllers", {})
    rl = ctrl.setdefault("rateloop", {"law": "bbs-do"})
    rl["gain"] = [1.0, 1.0, 1.0]
    # a first-order fit K/(tau s + 1) as the wrapper's second order: zeta 3, wn 6/tau (its slow pole
    # wn (zeta - sqrt(zeta^2 - 1)) ~ 1/tau), wn within the schema's 300 rad/s
    loop = {ax: (f.wn_rad_s, f.zeta) if f.order == 2 else (min(300.0, 6.0 / f.tau_s), 3.0) for ax, f in fits.items()}
    rl["wn_rad_s"] = [round(float(loop[ax][0]), 4) for ax in AXES]
    rl["zeta"] = [round(float(loop[ax][1]), 4) for ax in AXES]
    rl["delay_s"] = [round(float(fits[ax].delay_s), 4) for ax in AXES]
    rl["servo_gain_rad_s_per_rad"] = [round(fits[ax].gain, 3) for ax in AXES]
    # yaw's bias went into actuators.tail_deg.trim
    rl["servo_bias_rad_s"] = [round(fits["roll"].bias_rad_s, 4), round(fits["pitch"].bias_rad_s, 4), 0.0]
    for key in ("vel_bias_bw_rad_s", "acc_bias_tau_s", "ref_smooth_rad_s"):
        rl.setdefault(key, {"vel_bias_bw_rad_s": 0.3, "acc_bias_tau_s": 1.0, "ref_smooth_rad_s": 5.0}[key])
    rl.setdefault("rate_max_rad_s", [1.5, 1.5, 1.5])
    new["default_controller"] = "rateloop"
    for key in ("wn_rad_s", "zeta", "delay_s", "servo_gain_rad_s_per_rad", "servo_bias_rad_s"):
        prov.append({"key": f"controllers.rateloop.{key}", "value": rl[key], "status": "identified",
                     "derived_from": "the servo -> rate fits above (physics.b_matrix_1_s2 entries' servo_to_rate)"})
    from heliflight.control.rateloop import PROFILE_PHASE_MARGIN_DEG, max_attitude_gain

    for law in ("bbs-do", "bbs-gpio"):
        if law in ctrl and "k_r1" in ctrl[law]:
            k = [float(v) for v in ctrl[law]["k_r1"]]
            for i, ax in enumerate(AXES[:2]):
                f = fits[ax]
                k[i] = min(k[i], math.floor(10 * max_attitude_gain(f.wn_rad_s, f.zeta, f.delay_s)) / 10)
            ctrl[law]["k_r1"] = k
            prov.append({"key": f"controllers.{law}.k_r1", "value": k, "status": "derived",
                         "derived_from": f"<= the largest attitude gain with {PROFILE_PHASE_MARGIN_DEG:g} deg "
                                         "phase margin around the identified servo -> rate loop"})


def write_profile(new: dict, prov: list[dict], out: Path, command_line: str) -> Path:
    """Write the profile (provenance comment block on top) and ``<out stem>.provenance.yaml``."""
    lines = [f"# Identified profile, written by: {command_line}",
             "# Provenance of every model value (machine-readable: the .provenance.json beside this file):"]
    for p in prov:
        if p.get("status") == "identified" and "log" in p:
            lines.append(f"#   {p['key']} = {p['value']}: {p['log']} window {p['window_s'][0]}-{p['window_s'][1]} s, "
                         f"VAF {p['vaf_pct']} %, 1-sigma {p['stderr']}, confidence {p['confidence']}"
                         + (f", validation VAF {p['validation_vaf_pct']} %" if p.get("validation_vaf_pct") is not None
                            else ""))
        else:
            extra = p.get("why") or p.get("derived_from") or ""
            val = f" = {p['value']}" if "value" in p and p.get("status", "").startswith("identified") else ""
            lines.append(f"#   {p['key']}{val}: {p['status']}" + (f" ({extra})" if extra else ""))
    body = yaml.safe_dump(new, sort_keys=False, default_flow_style=None, width=110)
    out = Path(out)
    out.write_text("\n".join(lines) + "\n" + body)
    side = out.with_suffix(".provenance.json")  # not *.yaml: profile folders are globbed for profiles
    side.write_text(json.dumps({"profile": out.name, "command": command_line, "values": prov}, indent=1) + "\n")
    return side
