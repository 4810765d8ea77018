"""The flight core without a link or a clock: ticks in, setpoints, decisions and record rows out."""
from __future__ import annotations

import math

import numpy as np
import pytest

from heliflight.bridge.core import FlightCore, Tick
from heliflight.bridge.missions import make_mission
from heliflight.bridge.output import Output
from heliflight.bridge.safety import Action, Cause, Envelope, FailsafeMonitor
from heliflight.control.registry import make_controller
from heliflight.profile import load_profile
from heliflight.record_fields import CYCLE_FIELDS
from heliflight.types import StateEstimate

PROFILE = load_profile("xcell60_wang2019")
HOVER_NED_M = np.array([0.0, 0.0, -5.0])


def estimate(t_s: float, pos=HOVER_NED_M, roll_rad: float = 0.0) -> StateEstimate:
    return StateEstimate(t_s, np.array(pos, dtype=float), np.zeros(3), np.array([roll_rad, 0.0, 0.0]), np.zeros(3))


def core_for(output: str = "actuators", duration_s: float = 1.0) -> FlightCore:
    env = Envelope.from_profile(PROFILE)
    ctrl = make_controller("bbs-gpio", PROFILE) if output != "position" else None
    mission = make_mission("hover", HOVER_NED_M, 0.0, duration_s, "auto", env)
    core = FlightCore(FailsafeMonitor(0.1, 1.5), env, Output(output, "ardupilot", PROFILE, env), ctrl, mission, 100.0)
    core.start_streaming(0.0)
    return core


def tick(t_s: float, now_s: float | None = None, **kw) -> Tick:
    base = dict(now_s=t_s if now_s is None else now_s, est=estimate(t_s), telemetry_age_s=0.005,
                heartbeat_age_s=0.2, mode_ok=True, mode="GUIDED", armed=True, loop_gap_s=0.01)
    base.update(kw)
    return Tick(**base)


def fly(core: FlightCore, t0_s: float, n: int) -> list:
    rows = []
    for k in range(n):
        st = core.step(tick(t0_s + 0.01 * k))
        assert st.decision is None and st.setpoint is not None
        rows.append(core.finish(st, 0.002, 0.005))
    return rows


def test_commands_then_holds_then_completes_with_one_row_per_new_sample():
    core = core_for(duration_s=0.5)
    pre = core.step(tick(0.01))
    assert pre.setpoint is not None and core.finish(pre, 0.002, 0.005) is None  # pre-stream: no row
    core.take_over(core.mission, 0.02)
    rows = fly(core, 0.02, 10)
    assert all(len(r) == len(CYCLE_FIELDS) for r in rows)
    assert rows[3][0] == pytest.approx(0.03) and math.isnan(rows[3][CYCLE_FIELDS.index("truth.pos_ned_m.x")])
    held = core.step(tick(0.11, now_s=0.125))  # the same sample again: the previous setpoint, no law step
    assert held.held and held.setpoint is core.output.last and core.finish(held, 0.0, 0.0) is None
    for k in range(50):
        st = core.step(tick(0.12 + 0.01 * k))
        core.finish(st, 0.002, 0.005)
        done = core.is_complete(st)
        if done is not None:
            break
    assert done.action is Action.COMPLETE and done.cause is Cause.COMPLETE and st.t_m >= 0.5


@pytest.mark.parametrize("kw, cause, action", [
    (dict(loop_gap_s=1.03), Cause.LOOP_STALLED, Action.FAILSAFE),  # the process was stopped for a second
    (dict(mode_ok=False, mode="LOITER"), Cause.MODE_CHANGED, Action.STOP),
    (dict(armed=False), Cause.DISARMED, Action.STOP),
    (dict(heartbeat_age_s=1.6), Cause.HEARTBEAT_LOST, Action.FAILSAFE),
    (dict(telemetry_age_s=0.15), Cause.TELEMETRY_STALE, Action.FAILSAFE),
])
def test_each_trigger_ends_the_flight_with_its_cause_and_nothing_to_send(kw, cause, action):
    core = core_for()
    core.take_over(core.mission, 0.0)
    fly(core, 0.01, 5)
    st = core.step(tick(0.06, **kw))
    assert st.setpoint is None and st.decision.cause is cause and st.decision.action is action
    again = core.step(tick(0.07))  # latched: never back
    assert again.decision == st.decision and again.setpoint is None


def test_a_stall_between_the_tick_and_the_send_sends_nothing():
    core = core_for()
    core.take_over(core.mission, 0.0)
    fly(core, 0.01, 3)
    t = tick(0.04, now_s=10.0)
    st = core.step(t)
    assert st.setpoint is not None and core.late(t, 10.05) is None
    d = core.late(t, 10.0 + 0.3)  # SIGSTOP after the law ran
    assert d.cause is Cause.LOOP_STALLED and "not sent" in d.reason
    assert core.late(tick(0.05, now_s=0.0, world_waits=True), 5.0) is None  # lockstep: the SITL waited


def test_non_finite_estimate_never_reaches_an_output():
    core = core_for()
    core.take_over(core.mission, 0.0)
    fly(core, 0.01, 3)
    bad = Tick(0.04, estimate(0.04, pos=[math.nan, 0.0, -5.0]), 0.005, 0.2, True, "GUIDED", True, 0.01)
    st = core.step(bad)
    assert st.setpoint is None and st.decision.cause is Cause.CONTROLLER_FAULT and "non-finite" in st.decision.reason


def test_envelope_trips_after_its_persistence_on_sample_time():
    core = core_for()
    core.take_over(core.mission, 0.0)
    fly(core, 0.01, 3)
    steps = [core.step(Tick(0.04 + 0.01 * k, estimate(0.04 + 0.01 * k, roll_rad=0.9), 0.005, 0.2, True, "GUIDED",
                            True, 0.01)) for k in range(12)]
    first = next(k for k, s in enumerate(steps) if s.decision is not None)
    assert 9 <= first <= 11 and steps[first].decision.cause is Cause.ENVELOPE


def test_the_autopilot_reporting_its_estimate_degraded_for_a_second_hands_back():
    core = core_for(duration_s=10.0)
    core.take_over(core.mission, 0.0)
    fly(core, 0.01, 3)
    blip = core.step(tick(0.04, estimate_problem="GPS fix type 1 (0 satellites)"))
    assert blip.decision is None and core.step(tick(0.05)).decision is None  # one report is not a trip
    steps = [core.step(tick(0.06 + 0.01 * k, estimate_problem="EKF no absolute horizontal position"))
             for k in range(120)]
    first = next(k for k, s in enumerate(steps) if s.decision is not None)
    assert 99 <= first <= 101 and steps[first].decision.cause is Cause.ESTIMATE_DEGRADED
    assert "no absolute horizontal position" in steps[first].decision.reason
