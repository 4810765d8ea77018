"""Link additions for setup and the servo-level path, against a real pymavlink peer over loopback TCP."""
from __future__ import annotations

import math
import struct

import pytest
from link_peer import link_recv, recv_type

from heliflight.bridge import link as L

mavutil = L.mavutil
mav = L.mavlink


def test_servo_pwm_is_set_actuator_control_target_group0_nan_elsewhere(tcp_pair):
    peer, link = tcp_pair
    link.set_target(7, 1)
    link.send_servo_pwm({1: 1480, 4: 1530, 8: 1000})
    m = recv_type(peer, "SET_ACTUATOR_CONTROL_TARGET")
    assert (m.group_mlx, m.target_system, m.target_component) == (0, 7, 1)
    assert m.controls[0] == 1480 and m.controls[3] == 1530 and m.controls[7] == 1000
    assert all(math.isnan(m.controls[i]) for i in (1, 2, 4, 5, 6))
    # the bytes the Lua script unpacks: "<ffffffffBB" from payload byte 8 (after the uint64 time_usec)
    payload = m.get_msgbuf()[10:10 + m.get_msgbuf()[1]].ljust(43, b"\x00")
    vals = struct.unpack("<Q8fBBB", payload)
    assert vals[1] == 1480 and vals[4] == 1530 and vals[9:] == (0, 7, 1)
    with pytest.raises(ValueError, match="channels 1..8"):
        link.send_servo_pwm({9: 1500})


def test_servo_output_raw_and_ftp_are_typed_messages(tcp_pair):
    peer, link = tcp_pair
    s = link_recv(link, L.ServoOutputRaw,
                  lambda: peer.mav.servo_output_raw_send(123456, 0, *range(1100, 1108), *range(1200, 1208)))
    assert s.time_usec == 123456 and s.pwm_us[0] == 1100 and s.pwm_us[3] == 1103 and s.pwm_us[15] == 1207
    payload = bytes([1, 0, 0, 128, 4, 14, 0, 0, 0, 0, 0, 0, 0x93, 0x26, 0xA9, 0x61]) + bytes(235)
    f = link_recv(link, L.FileTransfer, lambda: peer.mav.file_transfer_protocol_send(0, 255, 191, payload))
    assert f.payload == payload and (f.target_system, f.target_component) == (255, 191)


def test_param_set_reboot_and_ftp_out(tcp_pair):
    peer, link = tcp_pair
    link.set_param("GUID_TIMEOUT", 0.5, mav.MAV_PARAM_TYPE_REAL32)
    m = recv_type(peer, "PARAM_SET")
    assert (m.param_id, m.param_value, m.param_type) == ("GUID_TIMEOUT", 0.5, mav.MAV_PARAM_TYPE_REAL32)
    link.reboot()
    m = recv_type(peer, "COMMAND_LONG")
    assert (m.command, m.param1) == (mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0)
    link.send_ftp(b"\x05\x00\x00\x03")
    m = recv_type(peer, "FILE_TRANSFER_PROTOCOL")
    assert bytes(m.payload[:4]) == b"\x05\x00\x00\x03" and len(m.payload) == 251
    pv = link_recv(link, L.ParamValue, lambda: peer.mav.param_value_send(b"SCR_ENABLE", 1.0, 2, 1400, 12))
    assert (pv.name, pv.value, pv.param_type, pv.index, pv.count) == ("SCR_ENABLE", 1.0, 2, 12, 1400)


def test_px4_bytewise_integer_parameters_round_trip():
    raw = L.param_of_float(3, mav.MAV_PARAM_TYPE_INT32, bytewise=True)
    assert struct.pack("<f", raw) == struct.pack("<i", 3)
    assert L.float_of_param(raw, mav.MAV_PARAM_TYPE_INT32, bytewise=True) == 3.0
    assert L.param_of_float(3, mav.MAV_PARAM_TYPE_INT32, bytewise=False) == 3.0
    assert L.float_of_param(0.5, mav.MAV_PARAM_TYPE_REAL32, bytewise=True) == 0.5
