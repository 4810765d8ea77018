"""The bridge's start-ups, flights and hand-backs replayed from the real firmware's recorded side of
the conversation (tests/data/firmware_tlogs, recorded by tools/record_firmware_tlogs.py on
ArduCopter-heli 4.5.7 SITL): the ArduPilot adapter and the flight core decide as they did on the
firmware, in milliseconds, every time the same way (``heliflight.bridge.replay``)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from heliflight.bridge import Bridge, BridgeConfig, BridgeError
from heliflight.bridge.link import OUR_COMPID, OUR_SYSID, mavlink
from heliflight.bridge.replay import ReplaySource
from heliflight.bridge.safety import Action, Cause
from heliflight.profile import load_profile

DATA = Path(__file__).resolve().parent / "data" / "firmware_tlogs"
PROFILE = load_profile("xcell60_wang2019")


def replay(name: str, end: str = "silence", **cfg):
    """Replay ``name``.tlog with the flags it was recorded with; (result or error, source, log lines)."""
    meta = json.loads((DATA / f"{name}.json").read_text())
    args = meta["command"].split()
    flag = lambda f, d=None: args[args.index(f) + 1] if f in args else d  # noqa: E731
    base = dict(connect="replay", mission=flag("--mission"), output=flag("--output"), arm="--arm" in args,
                takeoff_alt_m=float(flag("--takeoff-alt")) if "--takeoff-alt" in args else None,
                virtual_rc="--virtual-rc" in args, confirm_virtual_rc=True,
                duration_s=float(flag("--duration")) if "--duration" in args else None)
    base.update(cfg)
    src = ReplaySource(DATA / f"{name}.tlog", OUR_SYSID, OUR_COMPID, end=end)
    logs: list[str] = []
    bridge = Bridge(PROFILE, BridgeConfig(**base), log=logs.append, source=src)
    try:
        return bridge.run(), src, logs
    except BridgeError as exc:
        return exc, src, logs


def commands(src: ReplaySource) -> list[int]:
    return [m.command for _, m in src.sent_of("COMMAND_LONG")]


def modes_requested(src: ReplaySource) -> list[int]:
    return [int(m.param2) for _, m in src.sent_of("COMMAND_LONG") if m.command == mavlink.MAV_CMD_DO_SET_MODE]


def test_factory_firmware_refuses_rates_output_before_anything_is_touched():
    err, src, logs = replay("refused")
    assert isinstance(err, BridgeError) and "not set up for this flight" in str(err) and "heliflight setup" in str(err)
    assert "GUID_OPTIONS" in str(err)
    assert mavlink.MAV_CMD_COMPONENT_ARM_DISARM not in commands(src) and not modes_requested(src)
    assert not src.sent_of("SET_ATTITUDE_TARGET")


def test_flight_from_the_ground_interlock_arm_take_off_hover_and_hand_back_in_land():
    res, src, logs = replay("flight")
    assert res.completed and res.cause is Cause.COMPLETE and (res.fallback_mode, res.fallback_confirmed) == ("LAND", True)
    text = "\n".join(logs)
    for step in ("waiting for a usable position estimate", "virtual RC active", "motor interlock RC8 OFF",
                 "rotor run-up complete", "take-off done", "GUIDED confirmed", "vehicle disarmed"):
        assert step in text, step
    cmds = commands(src)
    arm = cmds.index(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert arm < cmds.index(mavlink.MAV_CMD_NAV_TAKEOFF)
    assert modes_requested(src)[-1] == 9  # LAND at the hand-back
    assert len(src.sent_of("SET_POSITION_TARGET_LOCAL_NED")) >= 700  # 8 s at 100 Hz, and the pre-stream
    assert res.t_s[-1] >= 8.0 - 0.05


def test_mode_change_by_another_gcs_stops_and_requests_nothing():
    res, src, logs = replay("mode")
    assert res.action == Action.STOP.value and res.cause is Cause.MODE_CHANGED and "LOITER" in res.failsafe
    assert set(modes_requested(src)) == {4}  # GUIDED only (take-off, take-over): the pilot's mode is never overridden
    assert res.fallback_mode is None


def test_disarm_in_flight_by_another_gcs_stops():
    res, src, logs = replay("disarm")
    assert res.cause is Cause.DISARMED and res.action == Action.STOP.value
    assert set(modes_requested(src)) == {4}


def test_firmware_gone_mid_flight_is_link_lost_and_nothing_more_is_sent():
    res, src, logs = replay("link", end="close")  # the firmware's process ended: its socket closed
    assert res.cause is Cause.LINK_LOST, res.failsafe
    t_last_sp = src.sent_of("SET_POSITION_TARGET_LOCAL_NED")[-1][0]
    t_end = src.frames[-1][0]
    assert t_last_sp <= t_end + 0.2  # the stream stopped within the telemetry timeout of the silence


@pytest.mark.parametrize("name", ["flight", "mode", "disarm"])
def test_replay_is_deterministic(name):
    a, sa, _ = replay(name)
    b, sb, _ = replay(name)
    assert a.cause is b.cause and len(a.t_s) == len(b.t_s)
    assert [t for t, _ in sa.sent] == [t for t, _ in sb.sent]


def test_gps_lost_in_flight_hands_back_in_land():
    """SIM_GPS_DISABLE 1 mid-hover on the firmware: its GPS_RAW_INT loses the fix; the bridge hands back
    in LAND (LOITER would hold a position the autopilot no longer has) and waits until it is disarmed."""
    res, src, logs = replay("gps_loss")
    assert res.cause is Cause.ESTIMATE_DEGRADED and "GPS fix type" in res.failsafe, res.failsafe
    assert (res.fallback_mode, res.fallback_confirmed) == ("LAND", True)
    assert modes_requested(src)[-1] == 9 and any("vehicle disarmed" in ln for ln in logs)
