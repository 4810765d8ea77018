"""Safety layer: envelope, estimator rejection of bad telemetry, limits, failsafe state machine."""
from __future__ import annotations

import math

import numpy as np
import pytest

from heliflight.bridge.estimate import Estimator
from heliflight.bridge.link import Attitude, AttitudeQuaternion, LocalPosition
from heliflight.profile import load_profile
from heliflight.bridge.safety import (
    Action, CycleInputs, Envelope, FailsafeMonitor, OutputLimiter, State, input_limiter, rates_limiter,
)
from heliflight.types import StateEstimate

PROFILE = load_profile("xcell60_wang2019")


def est(pos=(0, 0, -5), vel=(0, 0, 0), euler=(0, 0, 0), rates=(0, 0, 0)):
    return StateEstimate(0.0, np.array(pos, float), np.array(vel, float), np.array(euler, float), np.array(rates, float))


def test_envelope_from_profile_and_each_violation():
    env = Envelope.from_profile(PROFILE)
    assert env.max_tilt_rad == 0.6 and env.altitude_m == (-1.0, 40.0)
    assert env.violation(est()) is None
    assert "tilt" in env.violation(est(euler=(0.5, 0.4, 0)))
    assert "rate" in env.violation(est(rates=(0, 3.5, 0)))
    assert "speed" in env.violation(est(vel=(6, 6, 0)))
    assert "geofence" in env.violation(est(pos=(61, 0, -5)))
    assert "geofence" in env.violation(est(pos=(0, -61, -5)))
    assert "altitude" in env.violation(est(pos=(0, 0, -41)))
    assert "altitude" in env.violation(est(pos=(0, 0, 2)))  # 2 m below home


def test_estimator_rejects_non_finite_out_of_range_and_backwards_time():
    e = Estimator()
    assert not e.ready and e.estimate() is None
    assert e.on_attitude(Attitude(1000, (0.1, 0.0, 0.2), (0, 0, 0)), 1.0) is None
    assert e.on_local_position(LocalPosition(1000, (1, 2, -3), (0, 0, 0)), 1.0) is None
    good = e.estimate()
    assert good.t_s == 1.0 and good.pos_ned_m.tolist() == [1, 2, -3]
    bad = [
        e.on_local_position(LocalPosition(1010, (math.nan, 0, 0), (0, 0, 0)), 1.01),
        e.on_local_position(LocalPosition(1010, (0, 0, 0), (math.inf, 0, 0)), 1.01),
        e.on_local_position(LocalPosition(1010, (2e5, 0, 0), (0, 0, 0)), 1.01),
        e.on_local_position(LocalPosition(1010, (0, 0, 0), (200, 0, 0)), 1.01),
        e.on_attitude(Attitude(1010, (math.nan, 0, 0), (0, 0, 0)), 1.01),
        e.on_attitude(Attitude(1010, (0, 0, 0), (50.0, 0, 0)), 1.01),
        e.on_attitude(Attitude(990, (0, 0, 0), (0, 0, 0)), 1.01),
        e.on_attitude_quaternion(AttitudeQuaternion(1010, (2.0, 0, 0, 0), (0, 0, 0)), 1.01),
        e.on_attitude_quaternion(AttitudeQuaternion(1010, (math.nan, 0, 0, 0), (0, 0, 0)), 1.01),
    ]
    assert all(bad) and e.rejected == len(bad)
    after = e.estimate()  # nothing bad reached the estimate
    assert np.all(np.isfinite(np.concatenate((after.pos_ned_m, after.vel_ned_m_s, after.euler_rad, after.rates_frd_rad_s))))
    assert after.t_s == 1.0 and after.pos_ned_m.tolist() == [1, 2, -3]
    assert e.age_s(1.2) == pytest.approx(0.2)  # the good samples age: staleness will trip
    q = (math.cos(0.25), 0.0, 0.0, math.sin(0.25))  # yaw 0.5
    assert e.on_attitude_quaternion(AttitudeQuaternion(1020, q, (0, 0, 0.1)), 1.02) is None
    assert e.estimate().euler_rad[2] == pytest.approx(0.5)


def test_limiter_saturates_slews_and_refuses_non_finite():
    lim = OutputLimiter(np.array([-1.0, 0.0]), np.array([1.0, 1.0]), np.array([10.0, 1.0]))
    out, sat = lim.limit([2.0, 0.5], 0.01)
    assert out.tolist() == [1.0, 0.5] and sat == (True, False)
    out, sat = lim.limit([-1.0, 1.0], 0.01)  # slew: 0.1 and 0.01 per 10 ms
    assert out == pytest.approx([0.9, 0.51]) and sat == (True, True)
    with pytest.raises(ValueError, match="non-finite"):
        lim.limit([math.nan, 0.0], 0.01)
    u = input_limiter(PROFILE)
    out, _ = u.limit([1, 1, -1, 1], 0.01)
    assert out.tolist() == pytest.approx(list(PROFILE.u_max_rad[:2]) + [PROFILE.u_min_rad[2], PROFILE.u_max_rad[3]])
    r = rates_limiter(Envelope.from_profile(PROFILE))
    out, _ = r.limit([10, -10, 0, 1.5], 0.01)
    assert out.tolist() == [3.0, -3.0, 0.0, 1.0]


def inputs(**kw):
    base = dict(now_s=0.0, telemetry_age_s=0.01, heartbeat_age_s=0.2, mode_ok=True, mode="GUIDED", new_telemetry=True)
    base.update(kw)
    return CycleInputs(**base)


def test_failsafe_triggers_latch_and_pilot_override_wins():
    m = FailsafeMonitor(telemetry_timeout_s=0.1, heartbeat_timeout_s=1.5)
    assert m.evaluate(inputs(mode_ok=False, mode="LOITER")).action is Action.COMMAND  # before take-over
    m.activate()
    assert m.evaluate(inputs()).action is Action.COMMAND
    assert m.evaluate(inputs(new_telemetry=False)).action is Action.HOLD
    d = m.evaluate(inputs(mode_ok=False, mode="LOITER", telemetry_age_s=1.0))
    assert d.action is Action.STOP and "LOITER" in d.reason  # pilot wins over everything
    assert m.state is State.TRIPPED
    assert m.evaluate(inputs()).action is Action.STOP  # latched


@pytest.mark.parametrize("kw, word", [
    (dict(telemetry_age_s=0.101), "telemetry stale"),
    (dict(heartbeat_age_s=1.51), "heartbeat lost"),
])
def test_each_trigger_requests_the_fallback(kw, word):
    m = FailsafeMonitor(telemetry_timeout_s=0.1, heartbeat_timeout_s=1.5)
    m.activate()
    assert m.evaluate(inputs(telemetry_age_s=0.099, heartbeat_age_s=1.49)).action is Action.COMMAND
    d = m.evaluate(inputs(**kw))
    assert d.action is Action.FAILSAFE and word in d.reason


def test_envelope_excursion_must_persist():
    m = FailsafeMonitor(envelope_persist_s=0.1)
    m.activate()
    bad = "body rate p 3.1 rad/s > max"
    assert m.evaluate(inputs(telemetry_time_s=1.00, envelope_violation=bad)).action is Action.COMMAND
    assert m.evaluate(inputs(telemetry_time_s=1.05)).action is Action.COMMAND  # back inside: the clock restarts
    assert m.evaluate(inputs(telemetry_time_s=1.06, envelope_violation=bad)).action is Action.COMMAND
    assert m.evaluate(inputs(telemetry_time_s=1.15, envelope_violation=bad)).action is Action.COMMAND
    d = m.evaluate(inputs(telemetry_time_s=1.17, envelope_violation=bad))
    assert d.action is Action.FAILSAFE and "envelope" in d.reason and "0.11 s" in d.reason
