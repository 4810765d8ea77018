"""Seed 001 plant (Zou & Huo 2016): trim, input signs, frame, flapping lag, its linear model."""
import math

import numpy as np
import pytest

from heliflight.models.zouhuo2016 import (
    ZouHuo2016Params,
    actuator_inputs,
    hover_trim,
    rotor_force_torque_flu,
    rotor_inputs,
    seed000_linearisation,
    simplified_torque_model,
)
from heliflight.profile import load_profile
from sitl.integrate import integrate_zoh
from sitl.plants import make_plant


@pytest.fixture(scope="module")
def profile():
    return load_profile("raptor90_zouhuo2016")


@pytest.fixture(scope="module")
def plant(profile):
    return make_plant(profile)


def trim_state(plant, pos=(0.0, 0.0, -5.0)):
    tr = plant.trim
    return plant.initial_state([*pos, 0.0, 0.0, 0.0, tr.roll_rad, tr.pitch_rad, 0.0, 0.0, 0.0, 0.0])


def fly(plant, u, t_s, x0=None):
    return integrate_zoh(plant, 0.0, x0 or trim_state(plant), u, t_s, 0.002)


def test_hover_trim_is_an_equilibrium(plant):
    tr = plant.trim
    assert tr.thrust_n == pytest.approx(7.4 * 9.81, rel=2e-3)  # nearly the weight
    # tail thrust cancels the main-rotor anti-torque Cm T^1.5 + Dm over the arm lt (Sec. 3.1)
    assert tr.tail_thrust_n * 0.9 == pytest.approx(0.00452 * tr.thrust_n**1.5 + 0.08488, rel=0.01)
    assert abs(tr.roll_rad) < 0.05 and abs(tr.pitch_rad) < 0.05
    xd = plant(0.0, trim_state(plant), [0.0, 0.0, 0.0, 0.0])
    assert np.max(np.abs(xd)) < 1e-9
    x = fly(plant, [0.0] * 4, 2.0)
    assert np.max(np.abs(np.subtract(x, trim_state(plant)))) < 1e-6


@pytest.mark.parametrize(
    "u, check",
    [
        ([0.01, 0, 0, 0], lambda x0, x: x[2] < x0[2] - 0.1),  # collective up: climbs (NED z decreases)
        ([-0.01, 0, 0, 0], lambda x0, x: x[2] > x0[2] + 0.1),
        ([0, 0, 0.02, 0], lambda x0, x: x[6] > x0[6] + 0.05),  # lateral cyclic right: rolls right
        ([0, 0.02, 0, 0], lambda x0, x: x[7] > x0[7] + 0.05),  # aft cyclic: pitches nose up
        ([0, 0, 0, 0.05], lambda x0, x: x[8] > x0[8] + 0.05),  # right pedal: yaws nose right
        ([0, 0, 0, -0.08], lambda x0, x: x[8] < x0[8] - 0.05),  # less tail thrust: main-rotor torque yaws left
    ],
)
def test_input_signs(plant, u, check):
    x0 = trim_state(plant)
    x = fly(plant, u, 0.5, x0)
    assert check(x0, x)


def test_forward_disc_tilt_accelerates_forward_and_noses_down(plant):
    x = fly(plant, [0.0, -0.02, 0.0, 0.0], 0.3)  # forward cyclic
    assert x[3] > 0.05  # NED north velocity
    assert x[7] < plant.trim.pitch_rad - 0.05  # nose down


def test_flapping_lag_first_order(plant):
    tf = plant.params.flap_time_constant_s
    x = fly(plant, [0.0, 0.0, 0.01, 0.0], tf)
    # b rises 63 % of the commanded 0.01 rad in tau_f (roll rate feedback -p slightly reduces it)
    rise = (x[13] - plant.trim.flap_b_rad) / 0.01
    assert 0.58 < rise < 0.64


def test_full_model_matches_simplified_model_at_small_flapping(profile):
    p = ZouHuo2016Params.from_profile(profile)
    tm, tt, a, b = 75.0, 3.0, 0.01, -0.02
    _, tau = rotor_force_torque_flu(p, tm, tt, a, b)
    a_tau, tau_b = simplified_torque_model(p, tm)
    tau_simpl = a_tau @ [tt, a, b] + tau_b
    tau_t = 0.005066 * tt**1.5 + 0.008488  # tail anti-torque: in Delta_tau, not in (16)
    assert np.allclose(tau, tau_simpl + [0.0, tau_t, 0.0], atol=2e-3)


def test_actuator_map_inverse(profile):
    p = ZouHuo2016Params.from_profile(profile)
    tr = hover_trim(p)
    u = np.array([0.02, -0.03, 0.04, 0.1])
    tm, tt, a_ss, b_ss = rotor_inputs(p, tr, u, 0.7)
    back = actuator_inputs(p, tr, tm, tt, a_ss, b_ss, 0.7, [0.0, 0.0, 0.0])
    assert np.allclose(back, u)


def test_profile_linear_model_is_the_plant_linearisation(profile):
    lin = seed000_linearisation(ZouHuo2016Params.from_profile(profile))
    lm = profile.linear_model
    assert lm.mass_kg == lin["mass_kg"]
    assert lm.z_w_1_s == pytest.approx(lin["z_w_1_s"], rel=1e-4)
    assert lm.z_col_m_rad_s2 == pytest.approx(lin["z_col_m_rad_s2"], rel=1e-4)
    assert np.allclose(lm.a_matrix_1_s, lin["a_matrix_1_s"], rtol=1e-4, atol=1e-4)
    assert np.allclose(lm.b_matrix_1_s2, lin["b_matrix_1_s2"], rtol=1e-4, atol=1e-3)
    # the dropped pedal->roll/pitch entries are the ones named in the profile comment
    assert np.allclose(lin["b_dropped_1_s2"], [-68.50, -1.81], atol=0.01)


def test_perturbed_plant_is_seeded_and_off_trim(profile):
    a = make_plant(profile, np.random.default_rng(3), 0.1)
    b = make_plant(profile, np.random.default_rng(3), 0.1)
    assert a.params == b.params and a.params != make_plant(profile).params
    xd = a(0.0, trim_state(a), [0.0] * 4)
    assert all(math.isfinite(v) for v in xd) and np.max(np.abs(xd[3:6])) > 1e-3


def test_true_disturbances_vs_linear_model_at_trim(plant):
    """At trim the seed-000 linear model is exact in rotation; in translation it misses the tail
    rotor's side force, which the trimmed roll angle balances: d_v = g sin(roll_trim)."""
    d = plant.true_disturbances(0.0, trim_state(plant), [0.0] * 4)
    assert np.max(np.abs(d[[1, 4, 5]])) < 1e-9
    assert abs(d[3]) == pytest.approx(9.81 * math.sin(plant.trim.roll_rad), rel=0.05)
