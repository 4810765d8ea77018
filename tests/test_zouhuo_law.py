"""Zou & Huo 2016 law on its own plant: both Sec. 5 scenarios with the paper's gains.

The paper's gains are the profile's with c_omega = 15 (the profile ships 5, see its comment), flown
at 100 Hz (the paper simulates in continuous time); the shipped gains are flown at 50 Hz.
Measured (plant RK4 2 ms, tests/zouhuo_helpers.py), circle / comparison, paper gains:
max |roll| 0.336 / 0.516 rad, max |pitch| 0.478 / 0.505 rad, min barrier margin k_R - |Rbar3e|
0.378 / 0.381, max |position error| after 30 s [0.021, 0.044, 0.002] / [0.022, 0.045, 0.003] m,
after the velocity jump at 10 s (comparison) [0.83, 0.67, 0.05] m, max |eta| 0.24 m.
Shipped gains at 50 Hz: max tilt 0.468 / 0.509 rad, barrier margin 0.382 / 0.350, errors after
30 s [0.021, 0.045, 0.003] / [0.021, 0.046, 0.004] m, after the jump [0.88, 0.70, 0.035] m, cyclic
at its stops 0.3 % / 0.6 % of the time (paper gains at 50 Hz: ~60 %).
"""
import math

import numpy as np
import pytest

from heliflight.control.registry import make_controller
from heliflight.profile import ProfileError, load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import estimate_from_state, simulate
from zouhuo_helpers import run_zouhuo


def _variant(tmp_path_factory, old: str, new: str):
    src = open(load_profile("raptor90_zouhuo2016").source_path).read()
    assert old in src
    p = tmp_path_factory.mktemp("profiles") / "variant.yaml"
    p.write_text(src.replace(old, new))
    return load_profile(p)


@pytest.fixture(scope="module")
def profile():
    return load_profile("raptor90_zouhuo2016")


@pytest.fixture(scope="module")
def paper_profile(tmp_path_factory):
    return _variant(tmp_path_factory, "c_omega: 5.0", "c_omega: 15.0")


@pytest.fixture(scope="module")
def circle(paper_profile):
    return run_zouhuo(paper_profile, "zouhuo-circle", 60.0, control_dt_s=0.01)


@pytest.fixture(scope="module")
def compare(paper_profile):
    return run_zouhuo(paper_profile, "zouhuo-compare", 60.0, control_dt_s=0.01)


@pytest.fixture(scope="module")
def compare_shipped(profile):
    return run_zouhuo(profile, "zouhuo-compare", 60.0, control_dt_s=0.02)


def _err(run):
    return run.ref_ned_m - run.x[:, :3]


def test_paper_gains(paper_profile):
    g = paper_profile.gains("zouhuo")
    assert (g.c_p, g.c_v, g.c_r, g.b_r, g.c_psi, g.c_omega) == (0.5, 0.5, 4.0, 0.2, 1.0, 15.0)
    assert (g.k_eta, g.l_eta, g.alpha_eta, g.beta_eta, g.epsilon) == (4.0, 1.0, 4.0, 4.0, 0.1)
    assert list(g.sigma_m_s2) == [1, 1, 1] and list(g.varsigma_nm) == [0.1, 0.1, 0.1]


@pytest.mark.parametrize("case", ["circle", "compare", "compare_shipped"])
def test_singularity_free_and_barrier_holds(case, request):
    run = request.getfixturevalue(case)
    assert np.all(np.isfinite(run.x))
    tilt = np.abs(run.x[:, 6:8])
    assert tilt.max() < math.pi / 2
    assert tilt.max() < 0.7  # measured 0.52
    # Lemma 5 (ii): |Rbar3e| < k_R at every sample (measured margin >= 0.378)
    assert run.barrier_margin.min() > 0.25


def test_circle_tracking(circle):
    e = _err(circle)
    assert np.abs(e[0]).max() == pytest.approx(5.0)  # starts 5 m off on every axis (p(0) = [0, 5, 0])
    late = circle.t_s >= 30.0
    assert np.all(np.abs(e[late]).max(axis=0) < [0.05, 0.08, 0.02])  # measured 0.021, 0.044, 0.002
    assert np.abs(circle.x[:, 8]).max() < 0.05  # yaw held at psi_r = 0 (measured 0.011 rad)
    # auxiliary system (26) bounded and converging (Lemma 6)
    assert np.abs(circle.eta).max() < 0.5 and np.abs(circle.eta[-1]).max() < 0.02


def test_compare_tracking_through_velocity_jump(compare):
    e = _err(compare)
    after_jump = compare.t_s > 10.0
    assert np.all(np.abs(e[after_jump]).max(axis=0) < [1.5, 1.2, 0.2])  # measured 0.83, 0.67, 0.05
    late = compare.t_s >= 30.0
    assert np.all(np.abs(e[late]).max(axis=0) < [0.05, 0.08, 0.02])


def test_shipped_gains_track_without_cyclic_limit_cycle(compare_shipped, profile, tmp_path_factory):
    e = _err(compare_shipped)
    assert np.all(np.abs(e[compare_shipped.t_s > 10.0]).max(axis=0) < [1.5, 1.2, 0.2])  # 0.88, 0.70, 0.035
    assert np.all(np.abs(e[compare_shipped.t_s >= 30.0]).max(axis=0) < [0.05, 0.08, 0.02])
    at_stop = np.abs(compare_shipped.u_rad[:, 1:3]) >= profile.u_max_rad[1] - 1e-9
    assert at_stop.mean() < 0.03  # measured 0.3-0.6 %
    # the reason for the one gain change: the paper's c_omega at 50 Hz limit-cycles the cyclic
    paper = run_zouhuo(_variant(tmp_path_factory, "c_omega: 5.0", "c_omega: 15.0"), "zouhuo-circle", 20.0,
                       control_dt_s=0.02)
    late = paper.t_s > 10.0
    assert (np.abs(paper.u_rad[late, 1:3]) >= profile.u_max_rad[1] - 1e-9).mean() > 0.3


def test_inputs_within_limits_and_finite(profile, compare):
    assert np.all(np.isfinite(compare.u_rad))
    assert np.all(compare.u_rad >= profile.u_min_rad - 1e-12) and np.all(compare.u_rad <= profile.u_max_rad + 1e-12)


def test_bbs_without_singularity_guarantee_diverges_where_zouhuo_does_not(profile, compare):
    """The paper's Fig. 10 claim in our terms: from the 5 m initial offset of the comparison case,
    a law without the non-singular command attitude (BBS+GPIO, seed 000) rolls past 80 deg."""
    res = simulate(profile, "bbs-gpio", make_scenario("zouhuo-compare"), duration_s=5.0, control_dt_s=0.01)
    assert res.diverged and np.abs(res.x[:, 6]).max() > math.radians(80)
    assert np.abs(compare.x[:, 6]).max() < math.radians(40)


@pytest.mark.parametrize("axis, du_index", [(6, 2), (7, 1), (8, 3)])
def test_law_opposes_attitude_errors_through_the_frame_conversion(profile, axis, du_index):
    """On the hover reference, +0.1 rad of roll / pitch / yaw (NED/FRD: right, nose up, nose right)
    must give less lateral cyclic / less aft cyclic / less pedal than the level state: the z-up/FLU
    conversion of the law and its model inverse have the right signs."""
    ref = make_scenario("hover").trajectory(0.0)
    x = np.array([0.0, 0.0, -5.0] + [0.0] * 9)
    base = make_controller("zouhuo", profile).update(estimate_from_state(0.0, x), ref, 0.01)
    x[axis] = 0.1
    cmd = make_controller("zouhuo", profile).update(estimate_from_state(0.0, x), ref, 0.01)
    assert cmd.u_unsat_rad[du_index] < base.u_unsat_rad[du_index] - 0.005
    assert base.thrust_per_mass_m_s2 == pytest.approx(-9.81, abs=1e-6)


def test_gain_violating_eq32_is_rejected(tmp_path_factory):
    bad = _variant(tmp_path_factory, "alpha_eta: 4.0", "alpha_eta: 6.0")
    with pytest.raises(ProfileError, match="eq. 32"):
        make_controller("zouhuo", bad)
