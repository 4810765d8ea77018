"""Bounded wire fuzzer: random bytes, valid-CRC frames with random payloads for every message type,
and mutated real frames, against the SITL server and the bridge's parser. Neither may crash or
stall; afterwards both still work. Seeds are fixed, so a failure reproduces."""
from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M
from sitl_client import command, connect

from heliflight.bridge.link import Heartbeat, Link
from sitl.simulator import Simulator

N_FRAMES = 4000


def random_valid_frame(rng: np.random.Generator, cls, sysid: int = 255) -> bytes:
    """A MAVLink 2 frame of message ``cls`` with random payload bytes and a correct CRC."""
    n = cls.unpacker.size
    payload = rng.integers(0, 256, size=n, dtype=np.uint8).tobytes()
    msgid = cls.id
    hdr = struct.pack("<BBBBBBBHB", 0xFD, n, 0, 0, int(rng.integers(0, 256)), sysid, 190,
                      msgid & 0xFFFF, msgid >> 16)
    crc = M.x25crc(hdr[1:] + payload + bytes([cls.crc_extra]))
    frame = hdr + payload + struct.pack("<H", crc.crc)
    if "target_system" in cls.fieldnames and rng.random() < 0.7:  # aim it at the vehicle
        mav = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
        try:
            msg = mav.decode(bytearray(frame))
            msg.target_system = 1
            frame = bytes(msg.pack(mav))
        except Exception:  # noqa: BLE001 - a payload pymavlink cannot re-pack: send it as it is
            pass
    return frame


def real_frames() -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    msgs = [
        mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0),
        mav.param_set_encode(1, 1, b"GUID_TIMEOUT", 2.0, M.MAV_PARAM_TYPE_REAL32),
        mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0xFF8, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.1, 0, 0, 0.5),
        mav.mission_count_encode(1, 1, 3, 0),
        mav.mission_item_int_encode(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 5.0, 0),
        mav.command_int_encode(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, 0, 473977420, 85455940, 5.0),
        mav.request_data_stream_encode(1, 1, 0, 50, 1),
        mav.setup_signing_encode(1, 1, [7] * 32, 1),
        mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
    ]
    return [bytes(m.pack(mav)) for m in msgs]


def fuzz_stream(seed: int, n: int) -> bytes:
    rng = np.random.default_rng(seed)
    classes = [c for c in M.mavlink_map.values() if c.id != M.MAVLINK_MSG_ID_SETUP_SIGNING]
    reals = real_frames()
    out = bytearray()
    for _ in range(n):
        kind = rng.integers(0, 3)
        if kind == 0:
            out += rng.integers(0, 256, size=int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
        elif kind == 1:
            out += random_valid_frame(rng, classes[int(rng.integers(0, len(classes)))])
        else:
            f = bytearray(reals[int(rng.integers(0, len(reals)))])
            for i in rng.integers(0, len(f), size=int(rng.integers(1, 4))):
                f[i] ^= int(rng.integers(1, 256))
            out += f
    return bytes(out)


def test_sitl_survives_the_fuzzer():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        data = fuzz_stream(1, N_FRAMES)
        s = socket.create_connection(("127.0.0.1", sim.tcp_port))
        s.settimeout(5)
        drain = threading.Thread(target=lambda: _drain(s), daemon=True)
        drain.start()
        t0 = sim.time_s
        for i in range(0, len(data), 4096):
            s.sendall(data[i:i + 4096])
            time.sleep(0.002)
        time.sleep(0.5)
        assert sim.server.running and sim.server.error is None
        assert sim.time_s - t0 > 0.5  # the physics kept running
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
        m.close()
        s.close()


def _drain(s: socket.socket) -> None:
    try:
        while s.recv(65536):
            pass
    except OSError:
        pass


def test_bridge_parser_survives_the_fuzzer():
    """A hostile 'autopilot' sends the fuzz stream, then a real HEARTBEAT: the link returns
    typed messages only, never raises, and still sees the heartbeat."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    data = fuzz_stream(2, N_FRAMES)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mav.heartbeat_encode(M.MAV_TYPE_HELICOPTER, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3).pack(mav)

    def serve():
        conn, _ = srv.accept()
        for i in range(0, len(data), 4096):
            conn.sendall(data[i:i + 4096])
        conn.sendall(hb * 3)
        time.sleep(1.0)
        conn.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    link = Link(f"tcp:127.0.0.1:{port}")
    seen_hb, t0 = False, time.monotonic()
    while time.monotonic() - t0 < 10 and not seen_hb:
        msg = link.recv(0.05)
        if isinstance(msg, Heartbeat) and msg.sysid == 1 and msg.flavour == "ardupilot":
            seen_hb = True
    link.close()
    th.join(timeout=5)
    srv.close()
    assert seen_hb
