"""Frames and trajectories: conventions, conversions, analytic derivatives."""
import math

import numpy as np
import pytest

from heliflight.frames import (
    euler_from_quaternion,
    euler_rates_matrix,
    ned_from_zup,
    quaternion_from_euler,
    rotation_body_to_ned,
    wrap_pi,
)
from heliflight.trajectory import Circle, ClimbingFigureEight, Hover, starting_at


def test_rotation_is_orthonormal_and_zyx():
    r = rotation_body_to_ned(0.3, -0.2, 2.0)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    rz = rotation_body_to_ned(0, 0, math.pi / 2)
    np.testing.assert_allclose(rz @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # nose east at yaw 90 deg


@pytest.mark.parametrize("eul", [(0.1, -0.2, 0.3), (-1.0, 0.5, -2.5), (0.0, 0.0, math.pi - 1e-6)])
def test_quaternion_roundtrip(eul):
    np.testing.assert_allclose(euler_from_quaternion(quaternion_from_euler(*eul)), eul, atol=1e-9)


def test_euler_rates_matrix_inverts_body_rates():
    # pure body yaw rate at roll 0.3: Euler rates have roll-coupling terms
    h = euler_rates_matrix(0.3, 0.2)
    assert h[2, 2] == pytest.approx(math.cos(0.3) / math.cos(0.2))


def test_wrap_and_zup():
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    np.testing.assert_allclose(ned_from_zup([1, 2, 3]), [1, -2, -3])


def _check_derivs(traj, ts, h=1e-4):
    for t in ts:
        r0 = traj(t)
        rp, rm = traj(t + h), traj(t - h)
        for k in range(4):
            num = (rp.pos_ned_m[k] - rm.pos_ned_m[k]) / (2 * h)
            np.testing.assert_allclose(num, r0.pos_ned_m[k + 1], rtol=1e-5, atol=1e-6)
            numy = (rp.yaw_rad[k] - rm.yaw_rad[k]) / (2 * h)
            assert numy == pytest.approx(r0.yaw_rad[k + 1], abs=1e-6)


def test_figure_eight_derivatives_and_shape():
    f8 = ClimbingFigureEight()
    _check_derivs(f8, [1.0, 3.3, 8.0, 25.0, 61.7])
    assert f8(0).pos_ned_m[0].tolist() == [0.0, 0.0, 0.0]
    assert f8(80).pos_ned_m[0][2] == pytest.approx(-6 * (1 - math.exp(-16)))  # climbs (NED z < 0)
    assert f8(25.0).pos_ned_m[0][0] == pytest.approx(10 * (1 - math.cos(math.pi * 18 / 36)))
    assert f8(16.0).pos_ned_m[0][1] == pytest.approx(6.0)


def test_circle_is_seed001_circle_in_ned():
    c = Circle()
    _check_derivs(c, [0.5, 10.0, 33.0])
    p = c(math.pi / 2 / 0.2).pos_ned_m[0]  # quarter turn: z-up y = +5 -> NED y = -5
    np.testing.assert_allclose(p, [0.0, -5.0, -5.0], atol=1e-12)


def test_starting_at_moves_the_start():
    s = starting_at(ClimbingFigureEight(), [3.0, -2.0, -10.0], yaw_rad=1.0)
    np.testing.assert_allclose(s(0).pos_ned_m[0], [3.0, -2.0, -10.0])
    assert s(0).yaw_rad[0] == 1.0
    _check_derivs(s, [12.0])
    assert Hover().max_speed_m_s() == 0.0
