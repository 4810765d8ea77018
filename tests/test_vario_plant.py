"""Seed-002 VARIO plant: trim, input signs, rotor-speed state, gust entry, profile linear_model."""
import math

import numpy as np
import pytest

from heliflight.models.vario2010 import Vario2010Params, derivatives, hover_linearisation, hover_trim
from heliflight.profile import ProfileError, load_profile
from sitl.gusts import InducedVelocityGust
from sitl.plants import make_plant


@pytest.fixture(scope="module")
def profile():
    return load_profile("vario_martini2010")


@pytest.fixture(scope="module")
def plant(profile):
    return make_plant(profile)


def hover_state(plant):
    tr = plant.trim
    return plant.initial_state([0, 0, -5, 0, 0, 0, tr.roll_rad, tr.pitch_rad, 0, 0, 0, 0])


def test_paper_hover_numbers_fix_the_rotor(profile):
    p = Vario2010Params.from_profile(profile)
    tr = hover_trim(p)
    assert tr.rotor_speed_rad_s == pytest.approx(130.0, abs=0.5)  # [M2010] Sec. 5
    assert math.degrees(tr.u_abs_rad[0]) == pytest.approx(5.15, abs=0.05)  # hover collective
    assert p.k_mot_nm_rad * tr.u_abs_rad[0] == pytest.approx(3.66, rel=1e-3)  # Cmot = CM at hover
    # the tail thrust (left) is balanced by a small right roll, as real helicopters hover
    assert 0.0 < tr.roll_rad < 0.1


def test_trim_is_an_equilibrium(plant):
    xd = plant(0.0, hover_state(plant), [0.0, 0.0, 0.0, 0.0])
    assert len(xd) == 13
    assert np.max(np.abs(xd)) < 1e-8
    assert len(plant.rigid_state(hover_state(plant))) == 12


@pytest.mark.parametrize(
    "u, index, sign",
    [
        ([0.02, 0, 0, 0], 5, -1),  # collective up -> climbs (NED w' < 0)
        ([0.02, 0, 0, 0], 11, -1),  # ... and the engine torque reaction yaws the fuselage left
        ([0.02, 0, 0, 0], 12, +1),  # ... while the rotor, driven by Cmot = k_mot u1, speeds up
        ([0, 0.02, 0, 0], 10, +1),  # lon -> nose up, as seed 000
        ([0, 0, 0.02, 0], 9, +1),  # lat -> roll right
        ([0, 0, 0, 0.02], 11, +1),  # ped -> yaw right
    ],
)
def test_input_signs(plant, u, index, sign):
    assert sign * plant(0.0, hover_state(plant), u)[index] > 1e-3


def test_rotor_speed_mode_is_stable(plant):
    x = hover_state(plant)
    x[12] += 5.0
    assert plant(0.0, x, [0, 0, 0, 0])[12] < -0.1  # faster rotor: more drag than engine torque


def test_downward_gust_cuts_thrust(profile):
    gust = InducedVelocityGust(0.5)
    p = make_plant(profile, disturbance=gust)
    x = hover_state(p)
    t = 28.0 + math.pi / 2 / 2.1  # gust peak
    assert gust.induced_velocity_m_s(t) == pytest.approx(0.5)
    assert gust.induced_velocity_m_s(27.9) == 0.0 and gust.induced_velocity_m_s(33.1) == 0.0
    xd = p(t, x, [0, 0, 0, 0])
    assert xd[5] > 1.0  # sinks: thrust loss k_v W v_raf ~ 11 N on 7.5 kg
    # T v_t / W is near its maximum in v_t at the hover collective: the rotor speed barely moves
    # (the paper's Fig. 4: W ~ 130 rad/s through the gust)
    assert abs(xd[12]) < 1.0


def test_profile_linear_model_is_the_plants_hover_linearisation(profile):
    lm = hover_linearisation(Vario2010Params.from_profile(profile))
    pm = profile.linear_model
    assert pm.z_w_1_s == pytest.approx(lm["z_w_1_s"], rel=1e-3)
    assert pm.z_col_m_rad_s2 == pytest.approx(lm["z_col_m_rad_s2"], rel=1e-3)
    np.testing.assert_allclose(pm.a_matrix_1_s, lm["a_matrix_1_s"], rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(pm.b_matrix_1_s2, lm["b_matrix_1_s2"], rtol=1e-3, atol=1e-6)


def test_bad_physics_value_names_file_and_key(tmp_path):
    from heliflight.profile import PROFILE_DIR

    text = (PROFILE_DIR / "vario_martini2010.yaml").read_text().replace("rotor_radius_m: 0.9", "rotor_radius_m: -1")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ProfileError, match=r"bad.yaml: key 'physics.rotor_radius_m'"):
        load_profile(bad)


def test_external_force_disturbances_reach_the_vario(profile):
    from sitl.disturbances import Wang2019Disturbance

    p0 = make_plant(profile)
    p1 = make_plant(profile, disturbance=Wang2019Disturbance())
    x = hover_state(p0)
    d = np.array(p1(30.0, x, [0, 0, 0, 0])) - np.array(p0(30.0, x, [0, 0, 0, 0]))
    assert np.linalg.norm(d[3:6]) > 0.1 and np.linalg.norm(d[9:12]) > 0.1
    assert derivatives  # the model function is importable for tools
