"""An owner's first flight with nothing tuned: the predicted rate loop (identify --predict), the design
rules identify writes, its refusals of fits it cannot trust, and fly's rate-loop check."""
import json
import math

import numpy as np
import pytest

from heliflight.bridge.ardupilot_parm import parameters
from heliflight.cli import main
from heliflight.identify import design, plausible
from heliflight.identify.fit import RateLoopFit
from heliflight.identify.predict import AxisLoop, predict, simulate_axis
from heliflight.identify.run import AxisResult, Identification, Trace
from heliflight.profile import load_profile



def _params(profile) -> dict:
    return {v.name: float(v.value) for v in parameters(profile)} | {"ATC_ANG_RLL_P": 4.0, "ATC_ANG_PIT_P": 6.0,
                                                                     "ATC_ANG_YAW_P": 5.8, "ATC_ACCEL_R_MAX": 60000,
                                                                     "ATC_ACCEL_P_MAX": 60000, "ATC_ACCEL_Y_MAX": 60000}


def test_predicted_loop_of_the_xcell_is_the_one_the_firmware_flew():
    """Measured on the firmware flying our X-Cell (JSON backend, identify flight, cold boot):
    roll K 0.95 wn 23.9 zeta 0.54 delay 33 ms, pitch K 0.96 wn 18.9 zeta 0.42 delay 27 ms."""
    p = load_profile("xcell60_wang2019")
    roll, pitch = predict(p, _params(p), "roll"), predict(p, _params(p), "pitch")
    for f, (wn, zeta, delay) in ((roll, (23.9, 0.54, 0.033)), (pitch, (18.9, 0.42, 0.027))):
        assert f.gain == pytest.approx(1.0, abs=0.15)
        assert f.wn_rad_s == pytest.approx(wn, rel=0.25) and f.zeta == pytest.approx(zeta, abs=0.12)
        assert f.delay_s == pytest.approx(delay, abs=0.012)


def test_simulated_loop_follows_a_step_and_holds_it():
    loop = AxisLoop(a_1_s=48.0, b_rad_s2=236.0, ff=0.2, kp=0.05, ki=0.1, kd=0.0, ang_p_1_s=4.5,
                    accel_max_rad_s2=10.0, fltt_hz=20.0, flte_hz=20.0, servo_delay_s=0.005, servo_lag_s=0.015)
    y = simulate_axis(loop, np.full(800, 0.5))
    assert y[0] == 0.0 and abs(y[-1] - 0.5) < 0.01 and np.all(np.isfinite(y))


def test_identify_predict_writes_a_first_flight_profile_marked_predicted(tmp_path):
    parm = tmp_path / "a.parm"
    assert main(["setup", "--profile", "trex250_ppc", "--write-parm", str(parm)]) == 0
    out = tmp_path / "first.yaml"
    args = ["identify", "--predict", "--base", "trex250_ppc", "--autopilot-params", str(parm), "--out", str(out)]
    assert main(args) == 0
    p = load_profile(out)
    assert p.default_controller == "rateloop"
    rl = p.gains("rateloop")
    assert all(10 < w < 60 for w in rl.wn_rad_s[:2]) and all(0 < d < 0.1 for d in rl.delay_s)
    side = json.loads(out.with_suffix(".provenance.json").read_text())
    status = {v["key"]: v.get("status") for v in side["values"]}
    assert status["controllers.rateloop.wn_rad_s[0]"] == "predicted"
    assert status["controllers.rateloop.ref_smooth_rad_s"] == "derived"
    assert not any("tuned" in str(s) for s in status.values())
    assert main(["identify", "--predict", "--base", "trex250_ppc", "--out", str(out)]) == 2  # no parameters
    assert main(["identify", "--base", "trex250_ppc", "--out", str(out)]) == 2  # no logs, no --predict


def test_design_rules_give_the_values_measured_on_the_firmware():
    """The rules reproduce what was found on the firmware by hand (docs/identify.md): rate limit
    1.0/1.0/1.5 rad/s for a 3 rad/s trip, a 4 rad/s smoother for wn ~20, 1 s acceleration bias,
    0.3 rad/s velocity bias for seed 000's k_p1."""
    assert design.rate_max_rad_s(3.0) == [1.0, 1.0, 1.5]
    assert design.ref_smooth_rad_s([21.2, 20.2, 10.0]) == pytest.approx(4.04)
    assert design.acc_bias_tau_s(4.0) == 1.0
    assert design.vel_bias_bw_rad_s([3.8, 3.9]) == pytest.approx(0.317)
    k_z, k_w = design.heave_gains(0.05)
    assert k_w * 0.05 == pytest.approx(math.radians(30), rel=0.01) and k_z == pytest.approx(k_w / 2, abs=0.01)
    assert design.heave_gains(0.0) == design.heave_gains(design.HEAVE_DELAY_FLOOR_S)


def _fit(zeta=0.5, delay=0.03) -> RateLoopFit:
    return RateLoopFit("roll", 2, 1.0, 20.0, zeta, 2 * zeta / 20.0, delay, 0.0, 97.0)


def _trace(peak: float, role: str, vaf: float = 95.0) -> Trace:
    t = np.linspace(0, 1, 50)
    return Trace("x", t, (t, np.full(50, 0.4)), np.concatenate([np.full(25, peak), np.full(25, 0.4)]),
                 np.full(50, 0.4), vaf, role)


def test_refusals_name_the_axis_and_the_manoeuvre_to_fly_again():
    ok = AxisResult("roll", fit=_fit(), source="a.hfr", traces=[_trace(0.4, "fit")],
                    validations=[_trace(0.4, "validation", 96.0)])
    assert plausible.problems(Identification("rates", {"roll": ok}), 0.005) == []
    alone = AxisResult("roll", fit=_fit(), source="a.hfr", traces=[_trace(0.4, "fit")])
    p = plausible.problems(Identification("rates", {"roll": alone}), 0.005)
    assert len(p) == 1 and "none left to validate" in p[0] and "--mission identify:roll" in p[0]
    assert plausible.problems(Identification("rates", {"roll": alone}), 0.005, allow_unvalidated=True) == []
    poor = AxisResult("roll", fit=_fit(), traces=[_trace(0.4, "fit")], validations=[_trace(0.4, "validation", 40.0)])
    assert "VAF 40 %" in plausible.problems(Identification("rates", {"roll": poor}), 0.005)[0]
    instant = AxisResult("roll", fit=_fit(delay=0.0), traces=[_trace(0.4, "fit")],
                         validations=[_trace(0.4, "validation")])
    assert "below the servo and telemetry delays" in plausible.problems(Identification("rates", {"roll": instant}), 0.005)[0]
    ringing = AxisResult("roll", fit=_fit(zeta=1.33), traces=[_trace(0.7, "fit")],
                         validations=[_trace(0.4, "validation")])
    assert "rings" in plausible.problems(Identification("rates", {"roll": ringing}), 0.005)[0]


def test_fly_refuses_a_raw_law_too_stiff_for_the_identified_loop_and_warns_without_one(tmp_path, capsys):
    import yaml

    raw = yaml.safe_load(open(load_profile("ardupilot_sitl_heli").source_path))
    raw["controllers"]["bbs-gpio"]["k_r1"] = [10.0, 9.5]  # the paper's, as a base profile has them
    stiff = tmp_path / "stiff.yaml"
    stiff.write_text(yaml.safe_dump(raw, sort_keys=False))
    rc = main(["fly", "--profile", str(stiff), "--connect", "tcp:127.0.0.1:9", "--controller", "bbs-gpio",
               "--output", "rates"])
    err = capsys.readouterr().err
    assert rc == 2 and "phase margin around the identified roll rate loop" in err and "lower k_r1 to <=" in err
    rc = main(["fly", "--profile", "trex250_ppc", "--connect", "tcp:127.0.0.1:9", "--output", "rates"])
    err = capsys.readouterr().err
    assert "warning" in err and "no identified rate loop" in err


def test_figure_eight_fitted_to_a_small_field_and_left_alone_in_a_large_one():
    from heliflight.bridge.missions import FENCE_USE, check_envelope, make_mission
    from heliflight.bridge.safety import Envelope

    small = Envelope.from_profile(load_profile("trex250_ppc"))  # geofence +-20 m
    m = make_mission("figure8", (0.0, 0.0, -5.0), 0.0, None, "auto", small)
    assert m.scale == pytest.approx(FENCE_USE * 20.0 / 20.0) and "geofence north 20 m" in m.note
    xs = [float(m.trajectory(t).pos_ned_m[0][0]) for t in np.arange(0, m.duration_s, 0.5)]
    assert max(xs) == pytest.approx(16.0, abs=0.05) and check_envelope(m, small) == []
    large = Envelope.from_profile(load_profile("xcell60_wang2019"))
    m = make_mission("figure8", (0.0, 0.0, -5.0), 0.0, None, "auto", large)
    assert m.scale == 1.0 and m.note == ""
    from heliflight.bridge.missions import MissionError
    with pytest.raises(MissionError, match="no room for a figure eight"):
        make_mission("figure8", (19.5, 0.0, -5.0), 0.0, None, "auto", small)


@pytest.mark.parametrize("name", ["xcell60_wang2019", "trex250_ppc", "vario_martini2010"])
def test_shipped_parameter_files_are_what_setup_writes(name, tmp_path):
    """hardware_profiles/NAME.parm is `heliflight setup --profile NAME --write-parm` (PARM_FILES.md)."""
    from pathlib import Path

    from heliflight.bridge.ardupilot_parm import parm_text

    shipped = Path(load_profile(name).source_path).with_suffix(".parm").read_text()
    assert shipped == parm_text(load_profile(name))


def test_predicted_loop_of_the_firmwares_own_helicopter_from_its_servo_level_identification(tmp_path):
    """From ardupilot_sitl_heli_act's servo -> rate loop and copter-heli.parm's gains, the predicted
    GUIDED rate loop is the one the shipped ardupilot_sitl_heli identified from a flight of the same
    firmware where it matters to the law: its low-frequency lag (delay + 2 zeta / wn) and the largest
    attitude gain it allows (60 deg phase margin) within 15 %, the allowed gain on the conservative
    side. (wn, zeta and the delay apart trade against each other: two fits of the same loop, 40 rad/s
    and 0.48 behind 87 ms or 30 and 0.25 behind 71 ms, have the same lag.)"""
    from heliflight.control.rateloop import max_attitude_gain

    p = load_profile("ardupilot_sitl_heli_act")
    flown = load_profile("ardupilot_sitl_heli").gains("rateloop")
    params = {"ATC_RAT_RLL_P": 0.06, "ATC_RAT_RLL_I": 0.105, "ATC_RAT_RLL_D": 0.0001, "ATC_RAT_RLL_FF": 0.21,
              "ATC_RAT_PIT_P": 0.024, "ATC_RAT_PIT_I": 0.095, "ATC_RAT_PIT_D": 0.002, "ATC_RAT_PIT_FF": 0.19,
              "ATC_ANG_RLL_P": 4.0, "ATC_ANG_PIT_P": 6.0, "ATC_ACCEL_R_MAX": 60000, "ATC_ACCEL_P_MAX": 60000}
    for i, axis in enumerate(("roll", "pitch")):
        f = predict(p, params, axis)
        wn, zeta, delay = float(flown.wn_rad_s[i]), float(flown.zeta[i]), float(flown.delay_s[i])
        assert f.lag_s == pytest.approx(delay + 2 * zeta / wn, rel=0.15), axis
        k_pred, k_flown = max_attitude_gain(f.wn_rad_s, f.zeta, f.delay_s), max_attitude_gain(wn, zeta, delay)
        assert 0.85 * k_flown <= k_pred <= 1.02 * k_flown, (axis, k_pred, k_flown)


def test_every_laws_attitude_gain_is_held_to_the_phase_margin_of_the_identified_loop():
    """bbs k_r1, zouhuo c_r and ppc k_zeta (each the law's rate command per rad of attitude error) are
    capped by the same rule: the largest gain with 60 deg of phase margin around the identified
    roll/pitch loop; a base gain below it stays. AFLC/AADRC's poles have no validated rule: their
    provenance says so."""
    import yaml

    from heliflight.control.rateloop import max_attitude_gain
    from heliflight.identify.profile_out import build_profile

    base_raw = yaml.safe_load(open(load_profile("xcell60_wang2019").source_path))
    roll = RateLoopFit("roll", 2, 1.0, 28.0, 0.2, 2 * 0.2 / 28.0, 0.075, 0.0, 95.0)
    pitch = RateLoopFit("pitch", 2, 1.1, 22.0, 0.25, 2 * 0.25 / 22.0, 0.12, 0.0, 95.0)
    ident = Identification("rates", {"roll": AxisResult("roll", fit=roll, source="a"),
                                     "pitch": AxisResult("pitch", fit=pitch, source="a")})
    new, prov = build_profile(ident, base_raw, "xcell60_wang2019", name="x")
    per_axis = [math.floor(10 * max_attitude_gain(f.wn_rad_s, f.zeta, f.delay_s)) / 10 for f in (roll, pitch)]
    k_max = min(per_axis)
    assert 2.0 < k_max < 4.0  # below the paper's c_r 4.0 and k_zeta 6.0
    c = new["controllers"]
    assert c["zouhuo"]["c_r"] == k_max and c["ppc"]["k_zeta_1_s"] == [k_max, k_max]
    assert c["bbs-do"]["k_r1"] == per_axis  # bbs: per axis (its k_r1 is per axis)
    status = {p["key"]: p["status"] for p in prov}
    assert status["controllers.zouhuo.c_r"] == status["controllers.ppc.k_zeta_1_s"] == "derived"
    assert status["controllers.aadrc.translation_poles_1_s"] == "from base (no rule)"
