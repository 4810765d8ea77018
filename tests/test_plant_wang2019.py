"""Seed-000 plant (eq. 7): trim, signs, integration order, perturbation, disturbance profiles."""
import math

import numpy as np
import pytest

from heliflight.models.wang2019 import Wang2019Params
from heliflight.profile import load_profile
from sitl.disturbances import Wang2019Disturbance
from sitl.integrate import integrate_zoh, rk4_step
from sitl.plants import make_plant
from sitl.plants.wang2019 import Wang2019Plant


@pytest.fixture(scope="module")
def nominal():
    return Wang2019Params.from_profile(load_profile("xcell60_wang2019"))


def test_hover_trim_is_an_equilibrium(nominal):
    plant = Wang2019Plant(nominal)
    xd = plant(0.0, [1.0, 2.0, -5.0] + [0.0] * 9, [0.0] * 4)
    assert np.allclose(xd, 0.0)


@pytest.mark.parametrize(
    "u, index, sign",
    [
        ([0.01, 0, 0, 0], 5, -1),  # more collective (Zcol < 0): accelerates up (NED w' < 0)
        ([0, 0, 0.01, 0], 9, +1),  # lateral cyclic right: roll rate up (B[0][2] > 0)
        ([0, 0.01, 0, 0], 10, +1),  # longitudinal cyclic: pitch rate up
        ([0, 0, 0, 0.01], 11, +1),  # pedal: yaw rate up
    ],
)
def test_input_signs(nominal, u, index, sign):
    xd = Wang2019Plant(nominal)(0.0, [0.0] * 12, u)
    assert sign * xd[index] > 0


def test_tilt_accelerates_the_right_way(nominal):
    plant = Wang2019Plant(nominal)
    pitched = [0.0] * 6 + [0.0, 0.1, 0.0] + [0.0] * 3  # nose up
    rolled = [0.0] * 6 + [0.1, 0.0, 0.0] + [0.0] * 3  # right wing down
    assert plant(0, pitched, [0] * 4)[3] < 0  # nose up -> decelerate / fly backwards (north -)
    assert plant(0, rolled, [0] * 4)[4] > 0  # roll right -> accelerate east


def test_rk4_is_fourth_order(nominal):
    plant = Wang2019Plant(nominal, Wang2019Disturbance(t_start_s=0.0))
    x0 = [0.0] * 6 + [0.05, -0.03, 0.2, 0.3, -0.2, 0.1]
    u = [0.002, 0.001, -0.001, 0.003]
    ref = integrate_zoh(plant, 0.0, x0, u, 0.5, 1e-4)
    e1 = np.abs(np.subtract(integrate_zoh(plant, 0.0, x0, u, 0.5, 0.004), ref)).max()
    e2 = np.abs(np.subtract(integrate_zoh(plant, 0.0, x0, u, 0.5, 0.002), ref)).max()
    assert 12 < e1 / e2 < 20  # 2^4 = 16
    assert e2 < 1e-6


def test_rk4_step_exact_on_linear():
    x = rk4_step(lambda t, x, u: [x[1], -x[0]], 0.0, [1.0, 0.0], [], 0.01)
    assert x[0] == pytest.approx(math.cos(0.01), abs=1e-11)


def test_perturbation_is_seeded_and_bounded(nominal):
    a = nominal.perturbed(np.random.default_rng(3), 0.1)
    b = nominal.perturbed(np.random.default_rng(3), 0.1)
    assert a == b
    ratio = a.mass_kg / nominal.mass_kg
    assert 0.9 <= ratio <= 1.1 and ratio != 1.0
    assert a.g_m_s2 == nominal.g_m_s2
    assert 0.9 <= a.b_1_s2[0][2] / nominal.b_1_s2[0][2] <= 1.1
    assert a.b_1_s2[0][0] == 0.0  # structure kept


def test_disturbance_profiles_match_the_paper():
    d = Wang2019Disturbance()
    assert d(19.99) == (0.0,) * 6
    # Fd3 parabola: 0 at period start, +4.5 at T/4, 0 at T/2, -4.5 at 3T/4, continuous
    assert d.fd3_n(20.0) == pytest.approx(0.0)
    assert d.fd3_n(35.0) == pytest.approx(4.5)
    assert d.fd3_n(50.0 - 1e-9) == pytest.approx(d.fd3_n(50.0), abs=1e-6)
    assert d.fd3_n(65.0) == pytest.approx(-4.5)
    # taud1 trapezoid: ramps of 0.1 N m/s between +-1, continuous at every corner
    for t in (30.0, 40.0, 60.0, 70.0, 80.0):
        assert d.taud1_nm(t - 1e-9) == pytest.approx(d.taud1_nm(t), abs=1e-6)
    assert d.taud1_nm(35.0) == 1.0 and d.taud1_nm(65.0) == -1.0
    # taud2 ramp: 0.2 N m/s for 20 s of each 30 s period, then 0
    assert d.taud2_nm(39.0) == pytest.approx(3.8) and d.taud2_nm(45.0) == 0.0
    assert d.fd1_n(30.0) == pytest.approx(5.0) and d.fd2_n(27.5) == pytest.approx(-2.0)
    assert d.taud3_nm(25.0) == pytest.approx(1.0)


def test_lumped_disturbance_maps_body_force_through_R(nominal):
    """dV = R Fd / m, dOmega = J^-1 tau (eq. 7), seen as d1..d6 by a nominal-model observer."""
    dist = lambda t: (1.0, 2.0, 3.0, 0.5, 0.6, 0.7)  # noqa: E731
    plant = make_plant(load_profile("xcell60_wang2019"), disturbance=dist)
    x = [0.0] * 6 + [0.1, 0.2, 0.3] + [0.0] * 3
    d = plant.true_disturbances(0.0, x, [0.0] * 4)
    from heliflight.frames import rotation_body_to_ned

    dv = rotation_body_to_ned(0.1, 0.2, 0.3) @ np.array([1.0, 2.0, 3.0]) / nominal.mass_kg
    np.testing.assert_allclose(d[[2, 3, 0]], dv, rtol=1e-12)
    np.testing.assert_allclose(d[[4, 5, 1]], np.array([0.5, 0.6, 0.7]) / np.array(nominal.inertia_kg_m2), rtol=1e-12)
