"""Link layer against a real pymavlink peer over real loopback sockets and a pseudo-terminal."""
from __future__ import annotations

import math
import os
import socket
import time

import pytest
from link_peer import free_port, link_recv, recv_type

from heliflight.bridge import link as L
from heliflight.bridge.link import Link, LinkError

mavutil = L.mavutil
mav = L.mavlink


def ap_heartbeat(peer, custom_mode=4, armed=True, autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    peer.mav.heartbeat_send(mav.MAV_TYPE_HELICOPTER, autopilot, base, custom_mode, mav.MAV_STATE_ACTIVE)


def test_our_heartbeat_identifies_a_gcs_component_over_mavlink2(tcp_pair):
    peer, link = tcp_pair
    link.send_heartbeat()
    hb = recv_type(peer, "HEARTBEAT")
    assert hb.type == mav.MAV_TYPE_GCS
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (L.OUR_SYSID, 191) == (254, 191)
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 magic


def test_heartbeat_decodes_flavour_mode_and_arming(tcp_pair):
    peer, link = tcp_pair
    hb = link_recv(link, L.Heartbeat, lambda: ap_heartbeat(peer, 4, True))
    assert (hb.flavour, hb.mode, hb.armed, hb.sysid, hb.compid) == ("ardupilot", "GUIDED", True, 1, 1)
    px4_offboard = 6 << 16
    hb = link_recv(link, L.Heartbeat, lambda: ap_heartbeat(peer, px4_offboard, False, mav.MAV_AUTOPILOT_PX4))
    assert (hb.flavour, hb.mode, hb.armed) == ("px4", "OFFBOARD", False)
    assert L.decode_mode("px4", (4 << 16) | (3 << 24)) == "AUTO.LOITER"
    assert L.mode_number("px4", "HOLD") == (4, 3)
    assert L.mode_number("ardupilot", "LAND") == (9, 0)


def test_telemetry_converted_to_our_types_and_nan_passed_through(tcp_pair):
    peer, link = tcp_pair
    att = link_recv(link, L.Attitude, lambda: peer.mav.attitude_send(1234, 0.1, -0.2, 3.0, 0.4, 0.5, -0.6))
    assert att.time_boot_ms == 1234
    assert att.euler_rad == pytest.approx((0.1, -0.2, 3.0))
    assert att.rates_frd_rad_s == pytest.approx((0.4, 0.5, -0.6))
    pos = link_recv(link, L.LocalPosition,
                    lambda: peer.mav.local_position_ned_send(1240, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
    assert pos.pos_ned_m == pytest.approx((1.0, 2.0, -3.0)) and pos.vel_ned_m_s == pytest.approx((0.1, 0.2, -0.3))
    bad = link_recv(link, L.LocalPosition,
                    lambda: peer.mav.local_position_ned_send(1250, math.nan, 0, 0, 0, 0, 0))
    assert math.isnan(bad.pos_ned_m[0])  # the estimator rejects it, the link does not hide it
    pv = link_recv(link, L.ParamValue, lambda: peer.mav.param_value_send(b"GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32, 1, 0))
    assert (pv.name, pv.value) == ("GUID_OPTIONS", 8.0)


def test_rate_setpoint_wire_format(tcp_pair):
    peer, link = tcp_pair
    link.set_target(1, 1)
    link.send_rates(5000, (0.1, -0.2, 0.3), 0.55)
    m = recv_type(peer, "SET_ATTITUDE_TARGET")
    assert m.type_mask == 128
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == pytest.approx((0.1, -0.2, 0.3))
    assert m.thrust == pytest.approx(0.55) and (m.target_system, m.target_component) == (1, 1)
    assert m.time_boot_ms == 5000


def _frames(sock_conn, n: int, timeout: float = 3.0) -> list[bytes]:
    """The next ``n`` raw MAVLink 2 frames the peer's socket receives (split by their length byte)."""
    buf, out, t_end = b"", [], time.monotonic() + timeout
    sock_conn.port.setblocking(True)
    sock_conn.port.settimeout(0.1)
    while len(out) < n and time.monotonic() < t_end:
        try:
            buf += sock_conn.port.recv(4096)
        except TimeoutError:
            continue
        while len(buf) >= 12 and len(buf) >= 12 + buf[1]:
            size = 12 + buf[1]
            out.append(buf[:size])
            buf = buf[size:]
    return out


def test_setpoint_frames_are_byte_identical_to_pymavlink(tcp_pair):
    """The per-cycle setpoints are packed directly (no pymavlink message objects): every byte, the
    sequence numbers, the trailing-zero truncation and the CRC are what pymavlink itself packs."""
    peer, link = tcp_pair
    link.set_target(1, 1)
    mavgen = mav.MAVLink(None, srcSystem=L.OUR_SYSID, srcComponent=mav.MAV_COMP_ID_ONBOARD_COMPUTER)
    nan = float("nan")
    cases = [
        (lambda: link.send_rates(5000, (0.1, -0.2, 0.3), 0.55),
         lambda: mav.MAVLink_set_attitude_target_message(5000, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.1, -0.2, 0.3, 0.55)),
        (lambda: link.send_rates(0, (0.0, 0.0, 0.0), 0.0),
         lambda: mav.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)),
        (lambda: link.send_position_target(10, (1, 2, -3), (0.1, 0.2, 0.3), (0, 0, 0), 0.5, 0.01),
         lambda: mav.MAVLink_set_position_target_local_ned_message(10, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0, 1, 2, -3,
                                                                   0.1, 0.2, 0.3, 0, 0, 0, 0.5, 0.01)),
    ]
    sent = []
    for send, _ in cases:
        send()
        sent.append(link._m.mav.seq)
    link._clock = lambda: 12.345678  # the actuator frame carries the link clock in us
    link.set_target(1, 0)  # target component 0 ends the payload: the frame is truncated
    link.send_servo_pwm({1: 1500, 4: 1620})
    frames = _frames(peer, len(cases) + 1)
    expected = []
    for i, (_, build) in enumerate(cases):
        mavgen.seq = sent[i] - 1
        expected.append(build().pack(mavgen))
    mavgen.seq = link._m.mav.seq - 1
    expected.append(mav.MAVLink_set_actuator_control_target_message(
        12345678, 0, 1, 0, [1500.0, nan, nan, 1620.0, nan, nan, nan, nan]).pack(mavgen))
    assert frames == expected
    assert frames[-1][1] == mav.MAVLink_set_actuator_control_target_message.unpacker.size - 1  # MAVLink 2 truncation


def test_actuator_and_position_setpoints_and_rc_release(tcp_pair):
    peer, link = tcp_pair
    link.send_rc_override({1: 1600, 2: 1400, 3: 1500, 4: 1700})
    m = recv_type(peer, "RC_CHANNELS_OVERRIDE")
    assert (m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw) == (1600, 1400, 1500, 1700)
    assert m.chan5_raw == 65535 and m.chan9_raw == 0  # not ours: ignored
    link.release_rc_override([1, 2, 3, 4])
    m = recv_type(peer, "RC_CHANNELS_OVERRIDE")
    assert (m.chan1_raw, m.chan4_raw, m.chan5_raw) == (0, 0, 65535)
    link.send_actuators_px4([0.1, -0.2, 0.3, -0.4])
    m = recv_type(peer, "COMMAND_LONG")
    assert m.command == mav.MAV_CMD_DO_SET_ACTUATOR
    assert (m.param1, m.param2, m.param3, m.param4, m.param7) == pytest.approx((0.1, -0.2, 0.3, -0.4, 0.0))
    link.send_position_target(10, (1, 2, -3), (0.1, 0.2, 0.3), (0, 0, 0), 0.5, 0.01)
    m = recv_type(peer, "SET_POSITION_TARGET_LOCAL_NED")
    assert m.coordinate_frame == mav.MAV_FRAME_LOCAL_NED and m.type_mask == 0
    assert (m.x, m.y, m.z, m.yaw) == pytest.approx((1, 2, -3, 0.5))


def test_commands_message_interval_mode_and_param_read(tcp_pair):
    peer, link = tcp_pair
    link.request_message_interval("LOCAL_POSITION_NED", 200.0)
    m = recv_type(peer, "COMMAND_LONG")
    assert m.command == 511 and m.param1 == 32 and m.param2 == pytest.approx(5000.0)
    link.set_mode("px4", "OFFBOARD")
    m = recv_type(peer, "COMMAND_LONG")
    assert m.command == 176 and m.param1 == 1 and m.param2 == 6
    link.set_mode("ardupilot", "GUIDED")
    m = recv_type(peer, "COMMAND_LONG")
    assert (m.param1, m.param2) == (1, 4)
    link.request_param("GUID_OPTIONS")
    m = recv_type(peer, "PARAM_REQUEST_READ")
    assert m.param_id == "GUID_OPTIONS" and m.param_index == -1


def test_udp_connection_forms():
    port = free_port(socket.SOCK_DGRAM)
    link = Link(f"udpin:127.0.0.1:{port}")
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        hb = link_recv(link, L.Heartbeat, lambda: ap_heartbeat(peer))
        assert hb.flavour == "ardupilot"
        link.send_heartbeat()  # udpin replies to the last sender
        assert recv_type(peer, "HEARTBEAT").type == mav.MAV_TYPE_GCS
    finally:
        link.close()
        peer.close()


def test_serial_over_a_pseudo_terminal():
    master, slave = os.openpty()
    link = Link(os.ttyname(slave), baud=921600)
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.robust_parsing = True
    dec = mav.MAVLink(None)
    try:
        msg = enc.attitude_encode(77, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
        att = link_recv(link, L.Attitude, lambda: os.write(master, msg.pack(enc)))
        assert att.time_boot_ms == 77
        link.send_rates(1, (0.0, 0.0, 0.1), 0.5)
        buf = b""
        t_end = time.monotonic() + 2
        got = None
        while got is None and time.monotonic() < t_end:
            try:
                buf = os.read(master, 4096)
            except BlockingIOError:
                buf = b""
            for m in dec.parse_buffer(buf) or []:
                if m.get_type() == "SET_ATTITUDE_TARGET":
                    got = m
        assert got is not None and got.body_yaw_rate == pytest.approx(0.1)
    finally:
        link.close()
        os.close(slave)
        os.close(master)


@pytest.mark.parametrize("conn", ["bogus", "tcp:127.0.0.1", "udpin:host:notaport", "/dev/does-not-exist-heliflight"])
def test_bad_connection_strings_give_clear_errors(conn):
    with pytest.raises(LinkError, match="connection|serial"):
        Link(conn)


def test_tcp_refused_is_a_link_error():
    with pytest.raises(LinkError):
        Link(f"tcp:127.0.0.1:{free_port()}")
