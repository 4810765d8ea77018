"""Ground-station conformance of the SITL: sequence numbers, the parameter table and its encoding."""
import struct
import subprocess
import time
from pathlib import Path

import pytest
from sitl_client import M, command, connect, drain, param

from sitl import params as sp
from sitl.simulator import Simulator

FIRMWARE_SRC = Path("/work/.mirror/yusufaltintas+ardupilot-4.5.7-modifiye")


def int_bits(v: float) -> int:
    return struct.unpack("<i", struct.pack("<f", v))[0]


def bits_float(i: int) -> float:
    return struct.unpack("<f", struct.pack("<i", i))[0]


def set_raw(m, name: str, value: float, ptype: int, timeout_s: float = 2.0):
    m.mav.param_set_send(1, 1, name.encode(), value, ptype)
    return m.recv_match(type="PARAM_VALUE", blocking=True, timeout=timeout_s,
                        condition=f"PARAM_VALUE.param_id=='{name}'")


def test_sequence_numbers_count_every_packet():
    """Every packet on a link advances seq by one (mod 256): pymavlink sees 0 % loss."""
    with Simulator(flavour="ardupilot", noise="none", speedup=4.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 10000)
        seqs, t0 = [], time.monotonic()
        while len(seqs) < 600 and time.monotonic() - t0 < 5:
            msg = m.recv_match(blocking=True, timeout=0.5)
            if msg is not None and msg.get_srcSystem() == 1:
                seqs.append(msg.get_seq())
        assert len(seqs) == 600
        assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:]))
        assert m.packet_loss() == 0.0 and m.mav_count > 600
        m.close()


def test_px4_int_params_bytewise():
    """PX4 flavour: INT32 values travel byte-wise (as PX4 and MAVSDK/QGC do), floats as floats."""
    with Simulator(flavour="px4", noise="none", speedup=2.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        av = m.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=2)
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        assert not av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        m.mav.param_request_read_send(1, 1, b"MAV_SYS_ID", -1)
        pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
        assert pv.param_type == M.MAV_PARAM_TYPE_INT32 and int_bits(pv.param_value) == 1
        for name, value in (("NAV_DLL_ACT", 2), ("COM_OBL_RC_ACT", 4), ("SYSID_MYGCS", 245)):
            pv = set_raw(m, name, bits_float(value), M.MAV_PARAM_TYPE_INT32)
            assert pv.param_type == M.MAV_PARAM_TYPE_INT32 and int_bits(pv.param_value) == value
            assert sim.get_param(name) == value
        # an integer sent C-cast to PX4 is refused, never stored as 0
        pv = set_raw(m, "NAV_DLL_ACT", 3.0, M.MAV_PARAM_TYPE_REAL32)
        assert int_bits(pv.param_value) == 2 and sim.get_param("NAV_DLL_ACT") == 2
        pv = set_raw(m, "COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32)
        assert pv.param_type == M.MAV_PARAM_TYPE_REAL32 and pv.param_value == pytest.approx(0.5)
        m.close()


def test_ardupilot_ccast_and_firmware_types():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        av = m.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=2)
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        for name, ptype in (("SYSID_MYGCS", M.MAV_PARAM_TYPE_INT16), ("FS_GCS_ENABLE", M.MAV_PARAM_TYPE_INT8),
                            ("GUID_OPTIONS", M.MAV_PARAM_TYPE_INT32), ("GUID_TIMEOUT", M.MAV_PARAM_TYPE_REAL32)):
            m.mav.param_request_read_send(1, 1, name.encode(), -1)
            pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2, condition=f"PARAM_VALUE.param_id=='{name}'")
            assert pv.param_type == ptype
        assert param(m, "SYSID_MYGCS") == 254.0  # set up for heliflight: the bridge's system id
        m.close()


@pytest.mark.parametrize("flavour, name, bad, kept", [
    ("ardupilot", "GUID_TIMEOUT", -1.0, 0.5), ("ardupilot", "SYSID_MYGCS", 1e9, 254.0),  # 0.5, 254: set up
    ("ardupilot", "GUID_OPTIONS", 8.7, 8.0), ("ardupilot", "FS_GCS_TIMEOUT", float("nan"), 5.0),  # 8: set up for heliflight
    ("px4", "COM_OF_LOSS_T", -2.0, 1.0), ("px4", "MPC_XY_CRUISE", float("inf"), 5.0),
])
def test_param_set_out_of_range_refused(flavour, name, bad, kept):
    """Value unchanged, the current PARAM_VALUE back to the sender and a STATUSTEXT saying why."""
    with Simulator(flavour=flavour, noise="none", speedup=2.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        drain(m, 0.05)
        pv = set_raw(m, name, bad, M.MAV_PARAM_TYPE_REAL32)
        assert pv is not None and pv.param_value == pytest.approx(kept)
        assert sim.get_param(name) == kept
        st = m.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
        assert st is not None and name in st.text and st.severity == M.MAV_SEVERITY_WARNING
        m.close()


def test_table_defaults_valid_and_complete():
    for flavour, table in sp.TABLES.items():
        for spec in table.values():
            assert spec.problem(spec.default) is None, (flavour, spec.name)
            assert spec.mav_type in (sp.INT8, sp.INT16, sp.INT32, sp.REAL32)
    for name in ("SCR_ENABLE", "HFA_TIMEOUT_MS", "RC_OVERRIDE_TIME", "H_RSC_RUNUP_TIME",
                 "PILOT_SPEED_UP", "PILOT_SPEED_DN", "ARMING_CHECK"):
        assert name in sp.TABLES["ardupilot"]


@pytest.mark.skipif(not FIRMWARE_SRC.is_dir(), reason="ArduPilot 4.5.7 source mirror not present "
                    "(/work/.mirror/yusufaltintas+ardupilot-4.5.7-modifiye)")
@pytest.mark.parametrize("name, path, key", [
    ("GUID_TIMEOUT", "ArduCopter/Parameters.cpp", "GUID_TIMEOUT"),
    ("FS_GCS_TIMEOUT", "ArduCopter/Parameters.cpp", "FS_GCS_TIMEOUT"),
    ("LAND_SPEED", "ArduCopter/Parameters.cpp", "LAND_SPEED"),
    ("PILOT_SPEED_UP", "ArduCopter/Parameters.cpp", "PILOT_SPEED_UP"),
    ("PILOT_SPEED_DN", "ArduCopter/Parameters.cpp", "PILOT_SPEED_DN"),
    ("SYSID_MYGCS", "ArduCopter/Parameters.cpp", "SYSID_MYGCS"),
    ("WPNAV_SPEED", "libraries/AC_WPNav/AC_WPNav.cpp", "SPEED"),
    ("WPNAV_SPEED_UP", "libraries/AC_WPNav/AC_WPNav.cpp", "SPEED_UP"),
    ("WPNAV_SPEED_DN", "libraries/AC_WPNav/AC_WPNav.cpp", "SPEED_DN"),
    ("H_RSC_RUNUP_TIME", "libraries/AP_Motors/AP_MotorsHeli_RSC.cpp", "RUNUP_TIME"),
])
def test_ardupilot_ranges_match_firmware_source(name, path, key):
    src = subprocess.run(["git", "show", f"65f67013:{path}"], cwd=FIRMWARE_SRC / "repo", capture_output=True,
                         text=True, timeout=30).stdout
    block = src.split(f"@Param: {key}\n", 1)[1].split("@Param:", 1)[0]
    lo, hi = next(line.split("@Range:")[1].split() for line in block.splitlines() if "@Range:" in line)
    spec = sp.TABLES["ardupilot"][name]
    assert (spec.min, spec.max) == (float(lo), float(hi))
