"""Mission protocol, AUTO, CIRCLE and DO_REPOSITION on the SITL, driven by a plain pymavlink client."""
import math
import time

import pytest
from sitl_client import (M, arm_and_run_up, command, connect, drain, gcs_heartbeat, rc_override, set_mode, set_mode_px4,
                         set_param)

from sitl.autopilot import ARDUPILOT_MODES, PX4_MODES
from sitl.mission import ned_from_global
from sitl.simulator import Simulator

HOME = (47.397742, 8.545594, 488.0)  # sitl.engine.DEFAULT_HOME
FRAME_REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def latlon(n_m: float, e_m: float) -> tuple[int, int]:
    lat = HOME[0] + math.degrees(n_m / 6378137.0)
    lon = HOME[1] + math.degrees(e_m / (6378137.0 * math.cos(math.radians(HOME[0]))))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def plan(ardupilot: bool) -> list[tuple]:
    """(command, frame, params, x, y, z): take off to 6 m, 15 m north, 15 m east, land."""
    items = [(M.MAV_CMD_NAV_TAKEOFF, FRAME_REL, (0, 0, 0, math.nan), 0, 0, 6.0),
             (M.MAV_CMD_NAV_WAYPOINT, FRAME_REL, (0, 0, 0, math.nan), *latlon(15, 0), 6.0),
             (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, (1, 3.0, -1, 0), 0, 0, 0.0),
             (M.MAV_CMD_NAV_WAYPOINT, FRAME_REL, (1.0, 0, 0, math.nan), *latlon(15, 15), 6.0),
             (M.MAV_CMD_NAV_LAND, FRAME_REL, (0, 0, 0, math.nan), *latlon(15, 15), 0.0)]
    if ardupilot:  # item 0 is home (ignored on upload)
        items.insert(0, (M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_INT, (0, 0, 0, 0), *latlon(0, 0), HOME[2]))
    return items


def upload(m, items, timeout_s: float = 5.0) -> int:
    m.mav.mission_count_send(1, 1, len(items), 0)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        cmd, frame, p, x, y, z = items[msg.seq]
        m.mav.mission_item_int_send(1, 1, msg.seq, frame, cmd, 0, 1, *p, x, y, z, 0)
    raise AssertionError("mission upload: no MISSION_ACK")


def download(m, timeout_s: float = 5.0) -> list:
    m.mav.mission_request_list_send(1, 1, 0)
    cnt = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=timeout_s)
    assert cnt is not None
    items = []
    for seq in range(cnt.count):
        m.mav.mission_request_int_send(1, 1, seq, 0)
        it = m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=timeout_s, condition=f"MISSION_ITEM_INT.seq=={seq}")
        assert it is not None, f"no MISSION_ITEM_INT {seq}"
        items.append(it)
    m.mav.mission_ack_send(1, 1, 0, 0)
    return items


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_mission_upload_download_and_fly_auto(flavour):
    ardupilot = flavour == "ardupilot"
    with Simulator(flavour=flavour, noise="none", speedup=8.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        gcs_heartbeat(m)
        items = plan(ardupilot)
        assert upload(m, items) == M.MAV_MISSION_ACCEPTED
        got = download(m)
        assert len(got) == len(items)
        for it, (cmd, frame, p, x, y, z) in zip(got[1:] if ardupilot else got, items[1:] if ardupilot else items):
            assert (it.command, it.frame, it.x, it.y) == (cmd, frame, x, y) and it.z == pytest.approx(z)
        if ardupilot:
            home = got[0]
            assert (home.x, home.y) == latlon(0, 0) and home.z == pytest.approx(HOME[2])
            assert set_mode(m, ARDUPILOT_MODES["GUIDED"]) == 0
            sim.set_param("H_RSC_RUNUP_TIME", 2)
            # set up for heliflight, an armed vehicle lands on GCS heartbeat loss (FS_GCS_ENABLE 5,
            # PX4 NAV_DLL_ACT 3): the test is the GCS and keeps its heartbeat going
            gcs_heartbeat(m)
            arm_and_run_up(m)  # TradHeli: interlock low to arm, high for the run-up
        else:
            gcs_heartbeat(m)
            assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        gcs_heartbeat(m)
        assert command(m, M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
        auto = ARDUPILOT_MODES["AUTO"] if ardupilot else PX4_MODES["AUTO.MISSION"]
        assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=3, condition=f"HEARTBEAT.custom_mode=={auto}")
        reached, t0 = [], time.monotonic()
        t_beat = t0
        off = 1 if ardupilot else 0
        # the physics thread disarms before the server sends the last MISSION_ITEM_REACHED: wait for both
        while sim.autopilot.armed or len(reached) < len(items) - off:
            msg = m.recv_match(type=["MISSION_ITEM_REACHED", "HEARTBEAT"], blocking=True, timeout=0.1)
            if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                reached.append(msg.seq)
            if time.monotonic() - t_beat > 0.1:  # 0.8 s of simulation time at speedup 8
                gcs_heartbeat(m)
                t_beat = time.monotonic()
            assert time.monotonic() - t0 < 60, f"mission not finished: reached {reached}"
        assert reached == [off + k for k in range(len(items) - off)]
        x = sim.true_state()
        assert x[0] == pytest.approx(15.0, abs=1.0) and x[1] == pytest.approx(15.0, abs=1.0)
        assert x[2] == pytest.approx(0.0, abs=0.1) and not sim.autopilot.armed
        cur = m.recv_match(type="MISSION_CURRENT", blocking=True, timeout=3)
        assert cur is not None and cur.total == len(items)
        m.close()


def test_mission_protocol_errors():
    with Simulator(flavour="px4", noise="none", speedup=4.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        m.mav.mission_count_send(1, 1, 2, M.MAV_MISSION_TYPE_FENCE)
        ack = m.recv_match(type="MISSION_ACK", blocking=True, timeout=2)
        assert ack.type == M.MAV_MISSION_UNSUPPORTED
        # an item nobody asked for
        m.mav.mission_item_int_send(1, 1, 0, FRAME_REL, 16, 0, 1, 0, 0, 0, 0, 0, 0, 5.0, 0)
        assert m.recv_match(type="MISSION_ACK", blocking=True, timeout=2).type == M.MAV_MISSION_DENIED
        # a stalled upload is asked again, then abandoned with an error
        m.mav.mission_count_send(1, 1, 2, 0)
        reqs = []
        while True:
            msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=3)
            assert msg is not None
            if msg.get_type() == "MISSION_ACK":
                break
            reqs.append(msg.seq)
        assert reqs == [0] * 6 and msg.type == M.MAV_MISSION_ERROR
        # downloads of an empty plan, a bad sequence number, clear
        m.mav.mission_request_list_send(1, 1, 0)
        assert m.recv_match(type="MISSION_COUNT", blocking=True, timeout=2).count == 0
        m.mav.mission_request_int_send(1, 1, 3, 0)
        assert m.recv_match(type="MISSION_ACK", blocking=True, timeout=2).type == M.MAV_MISSION_INVALID_SEQUENCE
        m.mav.mission_clear_all_send(1, 1, 0)
        assert m.recv_match(type="MISSION_ACK", blocking=True, timeout=2).type == M.MAV_MISSION_ACCEPTED
        m.close()


def _take_off(m, sim, alt_m: float) -> None:
    """The TradHeli way: GUIDED, interlock low, arm, interlock high and run-up, NAV_TAKEOFF."""
    sim.set_param("H_RSC_RUNUP_TIME", 2)
    assert set_mode(m, ARDUPILOT_MODES["GUIDED"]) == 0
    arm_and_run_up(m)
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == 0
    deadline = time.monotonic() + 10
    while -sim.true_state()[2] < alt_m - 0.3:
        assert time.monotonic() < deadline, "take-off too slow"
        time.sleep(0.1)


def test_circle_mode_flies_round_a_centre_ahead():
    with Simulator(flavour="ardupilot", noise="none", speedup=8.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        assert set_param(m, "CIRCLE_RADIUS", 500.0) == 500.0
        _take_off(m, sim, 5.0)
        time.sleep(0.5)
        x0 = sim.true_state()
        yaw0 = sim.engine.est.euler_rad[2]
        centre = (x0[0] + 5.0 * math.cos(yaw0), x0[1] + 5.0 * math.sin(yaw0))
        assert set_mode(m, ARDUPILOT_MODES["CIRCLE"]) == 0
        t0, radii, angles = sim.time_s, [], []
        while sim.time_s - t0 < 12.0:
            x = sim.true_state()
            if sim.time_s - t0 > 3.0:
                radii.append(math.hypot(x[0] - centre[0], x[1] - centre[1]))
                angles.append(math.atan2(x[1] - centre[1], x[0] - centre[0]))
            time.sleep(0.05)
        assert min(radii) > 4.0 and max(radii) < 6.0
        swept = sum(math.remainder(b - a, 2 * math.pi) for a, b in zip(angles, angles[1:]))
        assert math.degrees(swept) == pytest.approx(20.0 * 9.0, rel=0.25)  # CIRCLE_RATE 20 deg/s
        m.close()


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_do_reposition(flavour):
    with Simulator(flavour=flavour, noise="none", speedup=8.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        lat, lon = latlon(10.0, -5.0)
        if flavour == "ardupilot":
            _take_off(m, sim, 4.0)
            rc_override(m, {3: 1500})  # collective centred: with no radio (1000) LOITER would descend
            assert set_mode(m, ARDUPILOT_MODES["LOITER"]) == 0
            m.mav.command_int_send(1, 1, FRAME_REL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan, lat, lon, 8.0)
            assert m.recv_match(type="COMMAND_ACK", blocking=True, timeout=2).result == M.MAV_RESULT_DENIED
            flags = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
            want_mode = ARDUPILOT_MODES["GUIDED"]
        else:
            assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan, math.nan, HOME[2] + 4.0) == 0
            time.sleep(1.5)
            flags = 0
            want_mode = PX4_MODES["AUTO.LOITER"]
        drain(m)
        m.mav.command_int_send(1, 1, FRAME_REL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, math.nan, lat, lon, 8.0)
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert sim.autopilot.mode == want_mode
        t0 = time.monotonic()
        want = ned_from_global(HOME, lat * 1e-7, lon * 1e-7, HOME[2] + 8.0)
        while math.dist(sim.true_state()[:3], want) > 0.5:
            assert time.monotonic() - t0 < 10, f"not there: {sim.true_state()[:3]} vs {want}"
            time.sleep(0.1)
        m.close()
