"""A plain pymavlink client for the SITL tests (real sockets, pymavlink's own codec)."""
from __future__ import annotations

import os
import struct
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from heliflight.bridge.link import OUR_SYSID  # noqa: E402

M = mavutil.mavlink


def connect(url: str, timeout_s: float = 5.0, sysid: int = OUR_SYSID, **kw):
    """Connect as the bridge does (``sysid``: the bridge's, = SYSID_MYGCS once set up; compid 191) and
    wait for the first HEARTBEAT. Against factory parameters a GCS is 255."""
    m = mavutil.mavlink_connection(url, source_system=sysid, source_component=191, dialect="ardupilotmega",
                                   autoreconnect=False, **kw)
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)
    assert hb is not None, f"no HEARTBEAT on {url}"
    return m, hb


def gcs_heartbeat(m) -> None:
    m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def command(m, cmd: int, *params: float, timeout_s: float = 3.0) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(1, 1, cmd, 0, *p)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if ack is not None and ack.command == cmd:
            return ack.result
    raise AssertionError(f"no COMMAND_ACK for command {cmd}")


def set_mode(m, custom_mode: int) -> int:
    return command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)


def set_mode_px4(m, main: int, sub: int = 0) -> int:
    return command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)


def param(m, name: str, timeout_s: float = 2.0) -> float:
    m.mav.param_request_read_send(1, 1, name.encode(), -1)
    msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=timeout_s,
                       condition=f"PARAM_VALUE.param_id=='{name}'")
    assert msg is not None, f"no PARAM_VALUE for {name}"
    return msg.param_value


def param_list(m, timeout_s: float = 3.0) -> set[str]:
    """PARAM_REQUEST_LIST, then the names of the PARAM_VALUEs until param_count of them (or a 0.5 s gap)."""
    m.mav.param_request_list_send(1, 1)
    names, t0 = set(), time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if pv is None:
            break
        names.add(pv.param_id)
        if len(names) == pv.param_count:
            break
    return names


def set_param(m, name: str, value: float, timeout_s: float = 2.0) -> float:
    m.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=timeout_s,
                       condition=f"PARAM_VALUE.param_id=='{name}'")
    assert msg is not None, f"PARAM_SET {name} not confirmed"
    return msg.param_value


def rates_setpoint(m, p=0.0, q=0.0, r=0.0, thrust=0.5) -> None:
    m.mav.set_attitude_target_send(0, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], p, q, r, thrust)


POS_ONLY = 0b110111111000  # position + yaw, ignore velocity/accel/yaw rate


def position_setpoint(m, x, y, z, yaw=0.0, mask=POS_ONLY) -> None:
    m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0)


def drain(m, quiet_s: float = 0.05, max_s: float = 0.3) -> None:
    """Discard what was already received (stale telemetry), for at most ``max_s``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < max_s and m.recv_match(blocking=True, timeout=quiet_s) is not None:
        pass


class Lockstep:
    """Drive a lockstep SITL: send one setpoint, wait for its step-complete LOCAL_POSITION_NED.

    The first step synchronises with a TIMESYNC round trip; afterwards each marker is exactly
    ``dt_ms`` later.
    Keep stepping without pauses over 0.25 s, or the SITL returns to free run.
    """

    def __init__(self, m, dt_ms: int = 10, collect=()):
        self.m = m
        self.dt_ms = dt_ms
        self.last_ms: int | None = None
        self.collect = set(collect)
        self.seen: list = []
        self.attitude = None
        self.position = None

    def _take(self, msg) -> None:
        t = msg.get_type()
        if t in self.collect:
            self.seen.append(msg)
        if t == "ATTITUDE":
            self.attitude = msg

    def step(self, send, timeout_s: float = 2.0):
        send()
        if self.last_ms is None:
            # TIMESYNC right behind the first setpoint: its reply (simulation time) follows that
            # step's markers, so it tells which LOCAL_POSITION_NED completed the step
            token = int(time.monotonic_ns() & 0x7FFFFFFFFFFF) | 1
            self.m.mav.timesync_send(0, token)
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                msg = self.m.recv_match(blocking=True, timeout=0.2)
                if msg is None:
                    continue
                self._take(msg)
                if msg.get_type() == "LOCAL_POSITION_NED":
                    self.position = msg
                if msg.get_type() == "TIMESYNC" and msg.ts1 == token:
                    self.last_ms = msg.tc1 // 1_000_000
                    assert self.position is not None and self.position.time_boot_ms == self.last_ms
                    self.seen = [x for x in self.seen if _stamp_ms(x) <= self.last_ms]
                    return self.position
            raise AssertionError("lockstep: no TIMESYNC reply to synchronise on")
        want = self.last_ms + self.dt_ms
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.m.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            self._take(msg)
            if msg.get_type() == "LOCAL_POSITION_NED" and msg.time_boot_ms >= want:
                assert msg.time_boot_ms == want, f"lockstep: step to {msg.time_boot_ms} ms, expected {want}"
                self.last_ms = want
                self.position = msg
                return msg
        raise AssertionError(f"lockstep: no step-complete LOCAL_POSITION_NED at {want} ms")


def _stamp_ms(msg) -> int:
    """Simulation time stamp of a message in ms (-1 for messages without one)."""
    t = getattr(msg, "time_boot_ms", None)
    if t is None:
        t = getattr(msg, "time_usec", -1000) // 1000
    return t


@pytest.fixture
def sitl_factory():
    """Start SITLs in-process (``Simulator(**kw)``); all are stopped after the test."""
    from sitl.simulator import Simulator

    sims = []

    def make(**kw):
        sim = Simulator(**kw).start()
        sims.append(sim)
        return sim

    yield make
    for sim in sims:
        sim.stop()


def rc_override(m, chans: dict[int, int]) -> None:
    """RC_CHANNELS_OVERRIDE: the given channels (1-based), every other of ch1-8 ignored (UINT16_MAX)."""
    ch = [65535] * 8 + [0] * 10
    for c, v in chans.items():
        ch[c - 1] = v
    m.mav.rc_channels_override_send(1, 1, *ch)


def wait_position(m, timeout_s: float = 10.0):
    """Wait out the EKF warm-up: the first LOCAL_POSITION_NED."""
    msg = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=timeout_s)
    assert msg is not None, "no LOCAL_POSITION_NED: EKF warm-up not over"
    return msg


def arm_and_run_up(m, timeout_s: float = 30.0) -> None:
    """The TradHeli start-up: interlock low, arm, interlock high, wait until the rotor is at speed."""
    wait_position(m)
    rc_override(m, {8: 1000})
    drain(m, max_s=0.1)
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    rc_override(m, {8: 1800})
    command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_RPM, 50_000)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rpm = m.recv_match(type="RPM", blocking=True, timeout=0.5)
        if rpm is not None and rpm.rpm1 >= 1500.0:
            return
    raise AssertionError("rotor run-up not complete")


class Ftp:
    """A minimal MAVLink FTP client (FILE_TRANSFER_PROTOCOL): one request, one reply."""

    HEADER = struct.Struct("<HBBBBBBI")

    def __init__(self, m, session: int = 0):
        self.m = m
        self.seq = 1
        self.session = session

    def request(self, opcode: int, data: bytes = b"", size: int | None = None, offset: int = 0,
                timeout_s: float = 2.0) -> dict:
        payload = bytearray(251)
        payload[:12] = self.HEADER.pack(self.seq, self.session, opcode, len(data) if size is None else size,
                                        0, 0, 0, offset)
        payload[12:12 + len(data)] = data
        want = (self.seq + 1) & 0xFFFF
        self.seq = (self.seq + 2) & 0xFFFF
        self.m.mav.file_transfer_protocol_send(0, 1, 1, list(payload))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.m.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=0.2)
            if msg is None:
                continue
            p = bytes(msg.payload)
            seq, ses, op, n, req, _, _, off = self.HEADER.unpack_from(p)
            if seq == want:
                return {"op": op, "size": n, "req": req, "offset": off, "data": p[12:12 + n], "session": ses,
                        "target": (msg.target_system, msg.target_component)}
        raise AssertionError(f"no FTP reply to opcode {opcode}")

    def upload(self, path: str, body: bytes) -> None:
        assert self.request(6, path.encode())["op"] == 128  # CreateFile
        for off in range(0, len(body), 239):
            assert self.request(7, body[off:off + 239], offset=off)["op"] == 128  # WriteFile
        assert self.request(1)["op"] == 128  # TerminateSession
