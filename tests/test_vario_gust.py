"""Seed 002 Sec. 5 reproduced: the VARIO rising through the vertical gust (0.3 and 0.5 m/s).

Paper claim: AADRC's tracking error is lower than AFLC's under the gust. Measured (45 s, 0.02 s
control step, RK4 2 ms; 3-D position error norm): gust 0.3 m/s: RMS AFLC 42.8 mm, AADRC 0.30 mm;
gust 0.5 m/s: RMS AFLC 46.2 mm, AADRC 0.45 mm (gust window 28-38 s: 63.1 vs 0.84 mm).
"""
import numpy as np
import pytest

from heliflight.profile import load_profile
from heliflight.sim import make_scenario, simulate


def errors(res):
    e = np.linalg.norm(res.x[:, 0:3] - res.ref_pos_ned_m, axis=1)
    gust = (res.t_s >= 28.0) & (res.t_s <= 38.0)
    return float(np.sqrt(np.mean(e**2))), float(np.sqrt(np.mean(e[gust] ** 2))), float(e.max())


@pytest.fixture(scope="module")
def runs():
    prof = load_profile("vario_martini2010")
    out = {}
    for v in ("0.3", "0.5"):
        for law in ("aflc", "aadrc"):
            res = simulate(prof, law, make_scenario(f"martini-gust-{v}"))
            assert not res.diverged, (law, v)
            out[law, v] = res
    return out


@pytest.mark.parametrize("v", ["0.3", "0.5"])
def test_aadrc_tracks_better_than_aflc_under_the_gust(runs, v):
    rms_aflc, gust_aflc, max_aflc = errors(runs["aflc", v])
    rms_aadrc, gust_aadrc, max_aadrc = errors(runs["aadrc", v])
    assert rms_aadrc < 0.1 * rms_aflc  # the paper's claim, with the margin we measure
    assert gust_aadrc < 0.1 * gust_aflc
    assert max_aadrc < max_aflc
    assert rms_aflc < 0.06 and max_aflc < 0.15  # AFLC is bounded too (both 'manage to stabilise')
    assert rms_aadrc < 0.002


def test_stronger_gust_hurts_aflc_more(runs):
    assert errors(runs["aflc", "0.5"])[1] > 1.1 * errors(runs["aflc", "0.3"])[1]


def test_attitude_and_inputs_stay_moderate(runs):
    for res in runs.values():
        assert np.max(np.abs(res.x[:, 6:8])) < 0.15  # roll/pitch
        assert np.mean(np.any(res.u_sat, axis=1)) < 0.02


def test_aadrc_at_a_fast_control_step():
    res = simulate(load_profile("vario_martini2010"), "aadrc", make_scenario("martini-gust-0.5"),
                   duration_s=12.0, control_dt_s=0.005)
    assert not res.diverged
    e = np.linalg.norm(res.x[:, 0:3] - res.ref_pos_ned_m, axis=1)
    assert float(np.sqrt(np.mean(e**2))) < 0.002


def test_aadrc_with_a_20_rad_s_eso_survives_parameter_uncertainty(tmp_path):
    """At the paper's 50 rad/s AADRC diverged in seed 3 of six seeded +-10 % VARIO variants (see
    heliflight/control/aadrc.py); with the position ESO at 20 rad/s these seeds fly, and AADRC
    still beats AFLC by an order of magnitude."""
    import dataclasses

    from heliflight.profile import PROFILE_DIR

    text = (PROFILE_DIR / "vario_martini2010.yaml").read_text()
    text = text.replace("eso_bandwidth_pos_rad_s: 50.0", "eso_bandwidth_pos_rad_s: 20.0")
    text = text.replace("eso_bandwidth_yaw_rad_s: 25.0", "eso_bandwidth_yaw_rad_s: 10.0")
    path = tmp_path / "vario_eso20.yaml"
    path.write_text(text)
    prof = load_profile(path)
    sc = dataclasses.replace(make_scenario("martini-gust-0.5"), perturb_fraction=0.1)
    for seed in (2, 3, 4):  # the seeds that diverge at 50 rad/s
        res_adrc = simulate(prof, "aadrc", sc, seed=seed)
        res_aflc = simulate(prof, "aflc", sc, seed=seed)
        assert not res_adrc.diverged and not res_aflc.diverged
        assert errors(res_adrc)[0] < 0.01
        assert errors(res_adrc)[0] < 0.1 * errors(res_aflc)[0]
