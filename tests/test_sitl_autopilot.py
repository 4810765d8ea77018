"""Autopilot behaviour per flavour over real sockets: modes, arming, take-off, failsafes."""
import time

import pytest
from sitl_client import (M, Lockstep, arm_and_run_up, command, connect, drain, gcs_heartbeat, position_setpoint,
                         rates_setpoint, set_mode, set_mode_px4, set_param, sitl_factory)  # noqa: F401 (fixture)

from sitl.autopilot import ARDUPILOT_MODES, PX4_MODES

GUIDED = ARDUPILOT_MODES["GUIDED"]


def wait_for(m, mtype: str, pred=lambda msg: True, timeout_s: float = 5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.2)
        if msg is not None and pred(msg):
            return msg
    raise AssertionError(f"no matching {mtype} within {timeout_s} s")


def wait_text(m, fragment: str, timeout_s: float = 5.0):
    return wait_for(m, "STATUSTEXT", lambda s: fragment.lower() in s.text.lower(), timeout_s)


def test_ardupilot_guided_arm_takeoff_and_offboard_loss(sitl_factory):
    # the firmware's defaults: GUID_TIMEOUT 3 s and no GCS failsafe (set up for heliflight the vehicle
    # would land after FS_GCS_TIMEOUT without GCS heartbeats, and time setpoints out after 0.5 s)
    sim = sitl_factory(flavour="ardupilot", lockstep=True, speedup=10.0, noise="none", factory_params=True)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}", sysid=255)  # a GCS at its default
    gcs_heartbeat(m)
    # take-off needs GUIDED and armed (the firmware answers FAILED)
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_FAILED
    m.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)  # the SET_MODE message
    ack = wait_for(m, "COMMAND_ACK", lambda a: a.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == GUIDED)
    assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
    arm_and_run_up(m)
    wait_for(m, "HEARTBEAT", lambda h: h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_ACCEPTED
    lpn = wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z < -4.8, timeout_s=5.0)
    assert abs(lpn.x) < 0.3 and abs(lpn.y) < 0.3
    # disarm in flight is refused unless forced
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED
    # rate setpoints in lockstep (climb-rate thrust 0.5 = hold), then silence
    set_param(m, "GUID_OPTIONS", 0)  # thrust as climb rate (the firmware default)
    lock = Lockstep(m)
    for _ in range(100):
        lock.step(lambda: rates_setpoint(m, thrust=0.5))
    t_last = lock.last_ms
    z_last = lock.position.z
    text = wait_text(m, "timeout", timeout_s=5.0)
    assert "holding" in text.text
    after = wait_for(m, "LOCAL_POSITION_NED")
    dt_s = (after.time_boot_ms - t_last) * 1e-3
    print(f"ArduPilot offboard loss detected {dt_s:.2f} s after the last setpoint (GUID_TIMEOUT 3 s)")
    assert 2.98 <= dt_s <= 3.4  # the marker is 10 ms after the setpoint
    hb = wait_for(m, "HEARTBEAT")
    assert hb.custom_mode == GUIDED and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    held = wait_for(m, "LOCAL_POSITION_NED", lambda p: p.time_boot_ms > after.time_boot_ms + 2000)
    assert abs(held.z - z_last) < 0.5 and abs(held.vz) < 0.3
    # land: descends and disarms on touch-down
    assert set_mode(m, ARDUPILOT_MODES["LAND"]) == M.MAV_RESULT_ACCEPTED
    wait_text(m, "disarming", timeout_s=8.0)
    assert sim.true_state()[2] == pytest.approx(0.0, abs=0.05)


def test_px4_offboard_needs_stream_then_loss_switches_to_hold(sitl_factory):
    sim = sitl_factory(flavour="px4", lockstep=True, speedup=10.0, noise="none")
    m, hb = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    assert hb.custom_mode == PX4_MODES["POSCTL"]
    assert set_mode_px4(m, 6) == M.MAV_RESULT_DENIED  # no setpoint stream yet
    wait_text(m, "Offboard refused")
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    lock = Lockstep(m)
    target = lambda: position_setpoint(m, 0.0, 0.0, -3.0)  # noqa: E731
    for _ in range(20):
        lock.step(target)
    assert set_mode_px4(m, 6) == M.MAV_RESULT_ACCEPTED  # streaming at 100 Hz of sim time
    for _ in range(500):
        lock.step(target)
    assert lock.position.z == pytest.approx(-3.0, abs=0.15)
    t_last = lock.last_ms
    text = wait_text(m, "offboard lost", timeout_s=5.0)
    after = wait_for(m, "LOCAL_POSITION_NED")
    dt_s = (after.time_boot_ms - t_last) * 1e-3
    print(f"PX4 offboard loss detected {dt_s:.2f} s after the last setpoint (COM_OF_LOSS_T 1 s)")
    assert 0.98 <= dt_s <= 1.4 and "holding" in text.text  # marker is 10 ms after the setpoint
    hb = wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == PX4_MODES["AUTO.LOITER"])
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    held = wait_for(m, "LOCAL_POSITION_NED", lambda p: p.time_boot_ms > after.time_boot_ms + 2000)
    assert held.z == pytest.approx(-3.0, abs=0.3)


def test_px4_takeoff_is_amsl_and_ends_in_hold(sitl_factory):
    sim = sitl_factory(flavour="px4", speedup=10.0, noise="none", home=(47.0, 8.0, 500.0))
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    assert set_param(m, "COM_OF_LOSS_T", 0.5) == pytest.approx(0.5)
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 490.0) == M.MAV_RESULT_DENIED  # below home
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 504.0) == M.MAV_RESULT_ACCEPTED
    wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == PX4_MODES["AUTO.TAKEOFF"])
    wait_text(m, "Takeoff complete", timeout_s=6.0)
    wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == PX4_MODES["AUTO.LOITER"])
    gpi = wait_for(m, "GLOBAL_POSITION_INT")
    assert gpi.relative_alt == pytest.approx(4000, abs=250) and gpi.alt == pytest.approx(504000, abs=250)


def test_gcs_heartbeat_loss_failsafe_and_pilot_hooks(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", speedup=10.0, noise="none", start="air")
    m, hb = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    assert hb.custom_mode == GUIDED and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert set_param(m, "FS_GCS_ENABLE", 5) == 5  # land on GCS loss
    gcs_heartbeat(m)
    wait_text(m, "GCS heartbeat lost", timeout_s=3.0)
    # from the SITL's own stamp of the heartbeat's arrival (the test's read after sending can be late)
    dt = sim.time_s - sim.autopilot.last_gcs_heartbeat_us / 1e6
    assert 5.0 <= dt <= 6.0  # FS_GCS_TIMEOUT 5 s
    wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == ARDUPILOT_MODES["LAND"])
    # the pilot takes over (mode switch) and the heartbeat can be silenced for link tests
    sim.inject("mode", "LOITER")
    wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == ARDUPILOT_MODES["LOITER"])
    sim.inject("stop_heartbeats")
    drain(m)  # a heartbeat may already be on its way
    assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.4) is None  # > 3 s of sim time
    sim.inject("stop_heartbeats", False)
    wait_for(m, "HEARTBEAT", timeout_s=1.0)
    with pytest.raises(ValueError):
        sim.inject("mode", "NOPE")
