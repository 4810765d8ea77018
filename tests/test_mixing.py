"""Swashplate mixing: ArduPilot factors, clamps, exact inverses, saturation feedback."""
import dataclasses
import math

import numpy as np
import pytest

from heliflight.mixing import ActuatorMap
from heliflight.profile import load_profile


@pytest.fixture(scope="module")
def amap() -> ActuatorMap:
    return ActuatorMap.from_profile(load_profile("xcell60_wang2019"))


def variant(amap, **kw) -> ActuatorMap:
    return dataclasses.replace(amap, **kw)


def test_profile_values(amap):
    assert amap.swashplate == "H3-120"
    assert amap.channels == (1, 2, 3, 4)
    assert amap.col_trim_deg == 5.0 and amap.cyclic_max_deg == 8.0


def test_thrust01_is_linear_in_collective_pitch(amap):
    assert amap.thrust01_from_dcol(math.radians(-8.0)) == pytest.approx(0.0)
    assert amap.thrust01_from_dcol(math.radians(7.0)) == pytest.approx(1.0)
    assert amap.thrust01_from_dcol(0.0) == pytest.approx(8.0 / 15.0)
    assert amap.thrust01_from_dcol(1.0) == 1.0  # clamped
    for t in (0.0, 0.2, 0.5, 0.9, 1.0):
        assert amap.thrust01_from_dcol(amap.dcol_from_thrust01(t)) == pytest.approx(t)
    assert amap.dcol_from_thrust01(2.0) == pytest.approx(math.radians(7.0))


def test_h3_120_matches_ardupilot_factors(amap):
    # pure right roll (positive dlat): left servo up, right servo down, rear unchanged
    base = amap.mix([0, 0, 0, 0]).servo_norm
    roll = amap.mix([0, 0, math.radians(4.0), 0]).servo_norm - base
    assert roll[0] == pytest.approx(2 * 0.45 * 0.866025 * 0.5, abs=1e-6)
    assert roll[1] == pytest.approx(-roll[0])
    assert roll[2] == pytest.approx(0.0, abs=1e-12)
    # nose-up pitch (positive dlon): front servos up half as much as rear goes down
    pitch = amap.mix([0, math.radians(4.0), 0, 0]).servo_norm - base
    assert pitch[0] == pytest.approx(0.45 * 0.5, abs=1e-6) and pitch[1] == pytest.approx(pitch[0])
    assert pitch[2] == pytest.approx(-2 * pitch[0])
    # collective moves all three servos equally
    col = amap.mix([math.radians(3.0), 0, 0, 0]).servo_norm - base
    assert col[0] == pytest.approx(col[1]) == pytest.approx(col[2]) == pytest.approx(2 * 3.0 / 15.0)
    assert col[3] == 0.0


def test_h1_is_direct(amap):
    h1 = variant(amap, swashplate="H1")
    r = h1.mix([0, math.radians(2.0), math.radians(8.0), 0])
    assert r.servo_norm[0] == pytest.approx(0.9)  # roll servo, AP 0.45 scale
    assert r.servo_norm[1] == pytest.approx(0.9 * 0.25)
    assert r.servo_norm[2] == pytest.approx(2 * 8.0 / 15.0 - 1)


def test_trim_pwm_and_reversal(amap):
    r = amap.mix([0, 0, 0, 0])
    assert set(r.pwm_us) == {1, 2, 3, 4}
    rev = variant(amap, reversed=(True, False, False, True)).mix([0, 0, math.radians(3.0), math.radians(5.0)])
    fwd = amap.mix([0, 0, math.radians(3.0), math.radians(5.0)])
    assert rev.servo_norm[0] == pytest.approx(-fwd.servo_norm[0])
    assert rev.servo_norm[3] == pytest.approx(-fwd.servo_norm[3])
    assert rev.pwm_us[1] - 1500 == pytest.approx(-(fwd.pwm_us[1] - 1500), abs=1)
    np.testing.assert_allclose(rev.u_applied_rad, fwd.u_applied_rad, atol=1e-12)


@pytest.mark.parametrize("swash", ["H1", "H3-120", "H3-140"])
@pytest.mark.parametrize("rev", [(False,) * 4, (True, False, True, True)])
def test_unmix_is_exact_inverse_inside_limits(amap, swash, rev):
    m = variant(amap, swashplate=swash, reversed=rev)
    rng = np.random.default_rng(1)
    # inside every limit, incl. servo travel (collective plus cyclic share the servo throw)
    lo = np.radians([-4.0, -2.0, -2.0, -20.0])
    hi = np.radians([3.0, 2.0, 2.0, 12.0])
    for u in rng.uniform(lo, hi, size=(50, 4)):
        r = m.mix(u)
        assert r.saturated == (False,) * 4
        np.testing.assert_allclose(r.u_applied_rad, u, atol=1e-9)
        np.testing.assert_allclose(m.servo_norm_to_u(r.servo_norm), u, atol=1e-9)
        # PWM is integer microseconds: inverse within the quantisation (< 0.05 deg)
        np.testing.assert_allclose(m.unmix_pwm(r.pwm_us), u, atol=math.radians(0.05))


def test_pitch_clamps_flag_and_realise(amap):
    r = amap.mix([0.0, 0.0, math.radians(20.0), math.radians(-40.0)])
    assert r.saturated == (False, False, True, True)
    assert r.u_applied_rad[2] == pytest.approx(math.radians(8.0))
    assert r.u_applied_rad[3] == pytest.approx(math.radians(-24.0))  # tail min -20 = trim 4 - 24


def test_servo_clip_is_reported_through_applied_input(amap):
    # full collective plus full cyclic drives swash1 past its travel
    u = [math.radians(7.0), math.radians(8.0), math.radians(8.0), 0.0]
    r = amap.mix(u)
    assert np.max(np.abs(r.servo_norm)) <= 1.0
    assert any(r.saturated[:3])
    # what is reported as applied is exactly what the clipped servos realise
    np.testing.assert_allclose(amap.mix(r.u_applied_rad).servo_norm, r.servo_norm, atol=1e-9)
    assert all(1000 <= v <= 2000 for v in r.pwm_us.values())


def test_nonfinite_input_rejected(amap):
    with pytest.raises(ValueError):
        amap.mix([math.nan, 0, 0, 0])
    with pytest.raises(ValueError):
        amap.mix([0, 0, 0])


def test_px4_controls_round_trip(amap):
    u = np.radians([2.0, -3.0, 1.5, 6.0])
    c = amap.u_to_controls(u)
    assert c[0] == pytest.approx(1.5 / 8.0) and c[1] == pytest.approx(-3.0 / 8.0)
    assert c[3] == pytest.approx(amap.thrust01_from_dcol(u[0]))
    np.testing.assert_allclose(amap.controls_to_u(c), u, atol=1e-12)
    # DO_SET_ACTUATOR path: servo norms
    np.testing.assert_allclose(amap.servo_norm_to_u(amap.mix(u).servo_norm), u, atol=1e-12)


def test_unmix_missing_channel_is_clear(amap):
    with pytest.raises(ValueError, match="channels"):
        amap.unmix_pwm({1: 1500, 2: 1500})
