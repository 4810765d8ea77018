"""SITL on the wire: TCP, UDP and pty transports, HEARTBEAT identity, stream rates, params, TIMESYNC."""
import socket
import time

import pytest
from sitl_client import (M, Lockstep, _stamp_ms, command, connect, drain, gcs_heartbeat, param, param_list, rates_setpoint, rc_override,
                         set_param, wait_position)

from sitl.ardupilot import HELIFLIGHT_SETUP
from sitl.simulator import Simulator


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize("flavour, autopilot", [("ardupilot", M.MAV_AUTOPILOT_ARDUPILOTMEGA),
                                                ("px4", M.MAV_AUTOPILOT_PX4)])
def test_tcp_heartbeat_identity(flavour, autopilot):
    with Simulator(flavour=flavour, noise="none", speedup=4.0) as sim:
        m, hb = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        assert hb.type == M.MAV_TYPE_HELICOPTER and hb.autopilot == autopilot
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert m.WIRE_PROTOCOL_VERSION == "2.0"
        # heartbeats at 1 Hz of simulation time (speedup 4: 4 per wall second)
        stamps = []
        t0 = time.monotonic()
        while len(stamps) < 3 and time.monotonic() - t0 < 3:
            if m.recv_match(type="HEARTBEAT", blocking=True, timeout=1):
                stamps.append(sim.time_s)
        assert len(stamps) == 3 and 0.7 < (stamps[2] - stamps[0]) / 2 < 1.3
        m.close()


def test_udp_out_and_pty():
    port = free_udp_port()
    with Simulator(flavour="px4", listen=(), out=(f"udp:127.0.0.1:{port}",), serial_pty=True, noise="none") as sim:
        assert sim.tcp_port is None and sim.pty_path.startswith("/dev/")
        u, hb = connect(f"udpin:127.0.0.1:{port}")
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4
        gcs_heartbeat(u)  # the GCS answers from its port: commands come back over the same path
        assert command(u, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
        home = u.recv_match(type="HOME_POSITION", blocking=True, timeout=2)
        assert home is not None and abs(home.latitude * 1e-7 - 47.397742) < 1e-6
        s, hb = connect(sim.pty_path, baud=921600)
        assert hb.type == M.MAV_TYPE_HELICOPTER
        assert param(s, "COM_OF_LOSS_T") == pytest.approx(1.0)
        assert command(s, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 20000) == M.MAV_RESULT_ACCEPTED
        imu = s.recv_match(type="HIGHRES_IMU", blocking=True, timeout=2)
        assert imu is not None and imu.zacc == pytest.approx(-9.8, abs=0.3)  # resting: specific force up
        u.close()
        s.close()


def count_rates(lock: Lockstep, n_steps: int, mtype: str) -> float:
    lock.collect, lock.seen = {mtype}, []
    t0 = None
    for _ in range(n_steps):
        msg = lock.step(lambda: rates_setpoint(lock.m))
        t0 = msg.time_boot_ms if t0 is None else t0
    t1 = lock.last_ms
    stamps = [_stamp_ms(x) for x in lock.seen]
    n = sum(1 for s in stamps if t0 < s <= t1)
    return n / ((t1 - t0) * 1e-3)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_message_interval_lockstep(flavour):
    with Simulator(flavour=flavour, lockstep=True, noise="none") as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        wait_position(m)  # ArduPilot: no LOCAL_POSITION_NED (the step marker) during the EKF warm-up
        for hz in (10, 100, 400):
            assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                           1e6 / hz) == M.MAV_RESULT_ACCEPTED
            lock = Lockstep(m)
            rate = count_rates(lock, 150, "ATTITUDE_QUATERNION")
            print(f"{flavour} lockstep: requested {hz} Hz, achieved {rate:.1f} Hz (sim time)")
            assert rate == pytest.approx(hz, rel=0.10)
            time.sleep(0.3)  # back to free run for the next command
        m.close()


def test_message_interval_realtime():
    with Simulator(flavour="ardupilot", noise="none", speedup=1.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        for hz in (10, 100, 400):
            assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 1e6 / hz) == 0
            drain(m, 0.02)
            n, t0 = 0, time.monotonic()
            while time.monotonic() - t0 < 1.5:
                if m.recv_match(type="HIGHRES_IMU", blocking=True, timeout=0.1):
                    n += 1
            rate = n / (time.monotonic() - t0)
            print(f"speedup 1: requested {hz} Hz, achieved {rate:.1f} Hz (wall clock)")
            assert rate == pytest.approx(hz, rel=0.20)
        # -1 disables, 0 restores the default, GET_MESSAGE_INTERVAL reports it
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, -1) == 0
        assert command(m, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE) == 0
        mi = m.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=1)
        assert mi.message_id == M.MAVLINK_MSG_ID_ATTITUDE and mi.interval_us == 250000
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == M.MAV_RESULT_DENIED
        m.close()


def test_request_data_stream_and_params_timesync():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 20, 1)
        drain(m, 0.1)
        n, t0 = 0, sim.time_s
        while sim.time_s - t0 < 1.0:
            if m.recv_match(type="ATTITUDE", blocking=True, timeout=0.5):
                n += 1
        assert 16 <= n / (sim.time_s - t0) <= 24
        # parameters: list, read, set (the offboard timeouts of the contract)
        names = param_list(m, timeout_s=2.0)
        assert {"GUID_TIMEOUT", "GUID_OPTIONS", "FS_GCS_ENABLE", "SYSID_MYGCS"} <= names
        # as set up by heliflight (0.5 s, thrust is thrust); reads right behind a list, over the
        # per-link budget, are queued and answered in order (as the firmware does), not dropped
        for name in ("GUID_TIMEOUT", "GUID_OPTIONS", "FS_GCS_ENABLE"):
            m.mav.param_request_read_send(1, 1, name.encode(), -1)
        got = {}
        t0 = time.monotonic()
        while len(got) < 3 and time.monotonic() - t0 < 2:
            pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if pv is not None and pv.param_id in ("GUID_TIMEOUT", "GUID_OPTIONS", "FS_GCS_ENABLE"):
                got[pv.param_id] = pv.param_value
        assert got["GUID_TIMEOUT"] == pytest.approx(HELIFLIGHT_SETUP["GUID_TIMEOUT"]) and len(got) == 3
        assert sim.get_param("GUID_OPTIONS") == HELIFLIGHT_SETUP["GUID_OPTIONS"] == 8
        assert set_param(m, "GUID_OPTIONS", 0) == 0  # back to the firmware default: thrust as climb rate
        assert sim.get_param("GUID_OPTIONS") == 0
        # TIMESYNC: the reply carries our ts1 and the SITL's simulation time in ns
        m.mav.timesync_send(0, 123456789)
        ts = m.recv_match(type="TIMESYNC", blocking=True, timeout=2, condition="TIMESYNC.ts1==123456789")
        assert ts is not None and abs(ts.tc1 * 1e-9 - sim.time_s) < 0.5
        m.close()


def test_bad_commands_are_acked_and_lose_nothing():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        nan = float("nan")
        assert command(m, M.MAV_CMD_DO_SET_MODE, 1, nan) == M.MAV_RESULT_DENIED
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, nan, 1000) == M.MAV_RESULT_DENIED
        assert command(m, 31999) == M.MAV_RESULT_UNSUPPORTED
        assert command(m, M.MAV_CMD_DO_SET_MODE, 1, 77) == M.MAV_RESULT_DENIED  # no such mode
        rc_override(m, {8: 1000})  # motor interlock off, or arming is refused
        m.write(b"\xfd\x09garbage-bytes\x00\xff" * 20)  # line noise: skipped by the parser
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3,
                          condition="HEARTBEAT.base_mode & 128")
        assert hb is not None and sim.server.error is None
        m.close()


def test_udp_listen_replies_to_the_sender():
    port = free_udp_port()
    with Simulator(flavour="px4", listen=(f"udp:127.0.0.1:{port}",), noise="none") as sim:
        assert sim.udp_ports == [port]
        from sitl_client import mavutil

        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=191,
                                       dialect="ardupilotmega")
        gcs_heartbeat(m)  # the SITL learns our address from the first datagram
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        m.close()
