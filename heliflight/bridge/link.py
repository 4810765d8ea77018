"""MAVLink link layer: the ONLY module of ``heliflight`` importing pymavlink.

Connection strings are pymavlink's (``udpin:0.0.0.0:14550``, ``udpout:HOST:PORT``, ``udp:``,
``tcp:HOST:PORT``, ``tcpin:``, or a serial device path such as ``/dev/ttyACM0`` with ``baud``).
Serial devices (and the SITL's pseudo-terminal) are opened with termios, so no pyserial is needed.
Received messages are converted to the frozen dataclasses below; no MAVLink object leaks out.
Values are passed on as received (NaN included): validation is the estimator's job.
We are sysid 254 (``OUR_SYSID``), compid 191 (MAV_COMP_ID_ONBOARD_COMPUTER) and send HEARTBEAT as MAV_TYPE_GCS.
"""
from __future__ import annotations

import math
import os
import select
import struct
import termios
import time
from dataclasses import dataclass
from typing import Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

# Not 255 (MAVProxy, QGroundControl, Mission Planner) nor 245 (MAVSDK): ArduPilot resets its GCS
# failsafe only on heartbeats from SYSID_MYGCS (GCS_Common.cpp, handle_heartbeat) and takes RC
# overrides only from it; ``heliflight setup`` makes SYSID_MYGCS the bridge's, so a ground station
# left attached at its default does not keep the failsafe from firing when the bridge dies.
OUR_SYSID = 254
OUR_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
DEFAULT_BAUD = 921600

ARDUPILOT_MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}
# PX4 custom_mode = (main << 16) | (sub << 24)
PX4_MODES = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3),
    "AUTO.LAND": (4, 6), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
MODE_ALIASES = {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "LAND": "AUTO.LAND"}  # PX4 names of fallbacks

MESSAGE_IDS = {
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "ATTITUDE_QUATERNION": mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "SERVO_OUTPUT_RAW": mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "HIGHRES_IMU": mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
    "EKF_STATUS_REPORT": mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    "GPS_RAW_INT": mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "RC_CHANNELS": mavlink.MAVLINK_MSG_ID_RC_CHANNELS,
    "EXTENDED_SYS_STATE": mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "RPM": mavlink.MAVLINK_MSG_ID_RPM,
}


class _FramePacker:
    """Unsigned MAVLink 2 frames of one message type, packed directly: payload (wire order),
    trailing zero bytes truncated, header, CRC-16/MCRF4XX with the message's CRC_EXTRA (MAVLink
    spec, "Serialization"). Byte-identical to pymavlink's ``MAVLink_message._pack``, without the
    message and header objects it builds per call: the setpoint goes out every cycle."""

    def __init__(self, msg_cls):
        self._payload = msg_cls.unpacker
        self._extra = bytes((msg_cls.crc_extra,))
        self._id_lo, self._id_hi = msg_cls.id & 0xFFFF, msg_cls.id >> 16

    def frame(self, mav, *wire_values) -> bytes:
        payload = self._payload.pack(*wire_values).rstrip(b"\0") or b"\0"
        head = _HEADER_V2.pack(253, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                               self._id_lo, self._id_hi)
        body = head + payload
        return body + _CRC.pack(mavlink.x25crc(body[1:] + self._extra).crc)


_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SET_ATTITUDE_TARGET = _FramePacker(mavlink.MAVLink_set_attitude_target_message)
_SET_ACTUATOR_CONTROL_TARGET = _FramePacker(mavlink.MAVLink_set_actuator_control_target_message)
_SET_POSITION_TARGET_LOCAL_NED = _FramePacker(mavlink.MAVLink_set_position_target_local_ned_message)


class LinkError(RuntimeError):
    """The connection could not be opened or used; the message says why."""


# --- typed messages ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Heartbeat:
    sysid: int
    compid: int
    flavour: str  # "ardupilot" | "px4" | "other"
    vehicle_type: int
    is_gcs: bool
    base_mode: int
    custom_mode: int
    armed: bool
    mode: str  # decoded mode name ("GUIDED", "OFFBOARD", "AUTO.LOITER", ...) or "MODE(n)"


@dataclass(frozen=True, slots=True)
class Attitude:
    time_boot_ms: int
    euler_rad: tuple[float, float, float]
    rates_frd_rad_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class AttitudeQuaternion:
    time_boot_ms: int
    q_wxyz: tuple[float, float, float, float]
    rates_frd_rad_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class LocalPosition:
    time_boot_ms: int
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: int

    @property
    def accepted(self) -> bool:
        return self.result == mavlink.MAV_RESULT_ACCEPTED


@dataclass(frozen=True, slots=True)
class ParamValue:
    name: str
    value: float
    param_type: int = 9  # MAV_PARAM_TYPE (9 = REAL32)
    index: int = -1
    count: int = 0


@dataclass(frozen=True, slots=True)
class EkfStatus:
    """EKF_STATUS_REPORT (ArduPilot): ``flags`` is a bit set of EKF_STATUS_FLAGS."""

    flags: int


@dataclass(frozen=True, slots=True)
class GpsRaw:
    fix_type: int  # GPS_FIX_TYPE: 3 = 3D fix and better
    satellites: int


@dataclass(frozen=True, slots=True)
class HomePosition:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_ned_m: tuple[float, float, float]  # home in the local NED frame of LOCAL_POSITION_NED


@dataclass(frozen=True, slots=True)
class RcChannels:
    """RC_CHANNELS: what the autopilot reads on each channel (radio and overrides), 0 = no value."""

    time_boot_ms: int
    pwm_us: tuple[int, ...]  # channels 1..18
    chancount: int
    rssi: int  # 0..254, 255 = unknown


@dataclass(frozen=True, slots=True)
class ExtendedSysState:
    landed_state: int  # MAV_LANDED_STATE: 1 on ground, 2 in air, 3 taking off, 4 landing


@dataclass(frozen=True, slots=True)
class Rpm:
    rpm1: float


@dataclass(frozen=True, slots=True)
class SysStatus:
    present: int
    enabled: int
    health: int


@dataclass(frozen=True, slots=True)
class Other:
    """Any other message, by name only (counted for rate checks)."""

    name: str


Message = (Heartbeat | Attitude | AttitudeQuaternion | LocalPosition | StatusText | CommandAck | ParamValue | EkfStatus
           | GpsRaw | HomePosition | RcChannels | ExtendedSysState | Rpm | SysStatus | Other)


def decode_mode(flavour: str, custom_mode: int) -> str:
    if flavour == "ardupilot":
        for name, num in ARDUPILOT_MODES.items():
            if num == custom_mode:
                return name
    elif flavour == "px4":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for name, (m, s) in PX4_MODES.items():
            if m == main and (s == sub or (s == 0 and m != 4)):
                return name
    return f"MODE({custom_mode})"


def mode_number(flavour: str, name: str) -> tuple[int, int]:
    """(custom_mode for ArduPilot | main_mode for PX4, sub_mode) of a mode name."""
    name = name.upper()
    if flavour == "ardupilot":
        if name not in ARDUPILOT_MODES:
            raise ValueError(f"unknown ArduPilot mode '{name}'; known: {sorted(ARDUPILOT_MODES)}")
        return ARDUPILOT_MODES[name], 0
    name = MODE_ALIASES.get(name, name)
    if name not in PX4_MODES:
        raise ValueError(f"unknown PX4 mode '{name}'; known: {sorted(PX4_MODES)}")
    return PX4_MODES[name]


def canonical_mode(flavour: str, name: str) -> str:
    name = name.upper()
    return MODE_ALIASES.get(name, name) if flavour == "px4" else name


def _flavour(autopilot: int) -> str:
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return "px4"
    return "other"


def convert(msg) -> Message | None:
    """A pymavlink message -> one of our dataclasses (None for BAD_DATA)."""
    name = msg.get_type()
    if name == "HEARTBEAT":
        fl = _flavour(msg.autopilot)
        return Heartbeat(
            sysid=msg.get_srcSystem(), compid=msg.get_srcComponent(), flavour=fl, vehicle_type=msg.type,
            is_gcs=msg.type == mavlink.MAV_TYPE_GCS, base_mode=msg.base_mode, custom_mode=msg.custom_mode,
            armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), mode=decode_mode(fl, msg.custom_mode),
        )
    if name == "ATTITUDE":
        return Attitude(msg.time_boot_ms, (msg.roll, msg.pitch, msg.yaw), (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    if name == "ATTITUDE_QUATERNION":
        return AttitudeQuaternion(msg.time_boot_ms, (msg.q1, msg.q2, msg.q3, msg.q4),
                                  (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    if name == "LOCAL_POSITION_NED":
        return LocalPosition(msg.time_boot_ms, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))
    if name == "STATUSTEXT":
        return StatusText(msg.severity, msg.text)
    if name == "COMMAND_ACK":
        return CommandAck(msg.command, msg.result)
    if name == "PARAM_VALUE":
        pid = msg.param_id
        if isinstance(pid, bytes):
            pid = pid.decode(errors="replace")
        return ParamValue(pid.rstrip("\x00"), float(msg.param_value), int(msg.param_type), int(msg.param_index),
                          int(msg.param_count))
    if name == "EKF_STATUS_REPORT":
        return EkfStatus(int(msg.flags))
    if name == "GPS_RAW_INT":
        return GpsRaw(int(msg.fix_type), int(msg.satellites_visible))
    if name == "HOME_POSITION":
        return HomePosition(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3, (msg.x, msg.y, msg.z))
    if name == "RC_CHANNELS":
        return RcChannels(msg.time_boot_ms, tuple(int(getattr(msg, f"chan{i}_raw")) for i in range(1, 19)),
                          int(msg.chancount), int(msg.rssi))
    if name == "EXTENDED_SYS_STATE":
        return ExtendedSysState(int(msg.landed_state))
    if name == "RPM":
        return Rpm(float(msg.rpm1))
    if name == "SYS_STATUS":
        return SysStatus(int(msg.onboard_control_sensors_present), int(msg.onboard_control_sensors_enabled),
                         int(msg.onboard_control_sensors_health))
    if name == "BAD_DATA":
        return None
    return _convert_setup(msg) or Other(name)


# --- setup and servo-level output: servo outputs, MAVLink FTP --------------------------------


@dataclass(frozen=True, slots=True)
class ServoOutputRaw:
    """SERVO_OUTPUT_RAW (36): what the autopilot drives on its outputs; ``pwm_us[i]`` = channel i+1 (1..16)."""

    time_usec: int
    port: int
    pwm_us: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class FileTransfer:
    """FILE_TRANSFER_PROTOCOL (110): the raw 251-byte payload (decoded by ``heliflight.bridge.mavftp``)."""

    target_system: int
    target_component: int
    payload: bytes


@dataclass(frozen=True, slots=True)
class AutopilotVersion:
    """AUTOPILOT_VERSION (148): capabilities (MAV_PROTOCOL_CAPABILITY bits) and flight_sw_version."""

    capabilities: int
    flight_sw_version: int

    @property
    def param_bytewise(self) -> bool:
        """Integer parameters travel byte-wise in the float field (PX4), not cast (ArduPilot)."""
        return bool(self.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)


Message = Message | ServoOutputRaw | FileTransfer | AutopilotVersion


def _convert_setup(msg) -> Message | None:
    name = msg.get_type()
    if name == "SERVO_OUTPUT_RAW":
        pwm = tuple(int(getattr(msg, f"servo{i}_raw", 0) or 0) for i in range(1, 17))
        return ServoOutputRaw(int(msg.time_usec), int(msg.port), pwm)
    if name == "FILE_TRANSFER_PROTOCOL":
        return FileTransfer(int(msg.target_system), int(msg.target_component), bytes(msg.payload))
    if name == "AUTOPILOT_VERSION":
        return AutopilotVersion(int(msg.capabilities), int(msg.flight_sw_version))
    return None


def float_of_param(value: float, param_type: int, bytewise: bool) -> float:
    """PARAM_VALUE.param_value -> the parameter's value. PX4 encodes integers byte-wise (the int's bytes
    in the float field, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts to float."""
    fmt = _PARAM_INT_FORMATS.get(param_type)
    if not bytewise or fmt is None:
        return float(value)
    raw = struct.pack("<f", value)
    return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])


def param_of_float(value: float, param_type: int, bytewise: bool) -> float:
    """Inverse of ``float_of_param``: the float to put in PARAM_SET.param_value."""
    fmt = _PARAM_INT_FORMATS.get(param_type)
    if not bytewise or fmt is None:
        return float(value)
    raw = struct.pack(fmt, int(round(value))).ljust(4, b"\x00")
    return struct.unpack("<f", raw)[0]


_PARAM_INT_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}  # MAV_PARAM_TYPE_UINT8..INT32


# --- serial without pyserial ------------------------------------------------------------------


class _TermiosSerial(mavutil.mavfile):
    """A serial device or pseudo-terminal opened raw with termios (Linux/macOS)."""

    def __init__(self, device: str, baud: int, source_system: int, source_component: int):
        try:
            fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise LinkError(f"cannot open serial device {device}: {exc.strerror}") from None
        try:
            attrs = termios.tcgetattr(fd)
            attrs[0] = 0  # iflag: raw
            attrs[1] = 0  # oflag
            attrs[2] = termios.CS8 | termios.CREAD | termios.CLOCAL
            attrs[3] = 0  # lflag: no echo, non-canonical
            speed = getattr(termios, f"B{int(baud)}", None)
            if speed is None:
                raise LinkError(f"unsupported baud rate {baud} for {device}")
            attrs[4] = attrs[5] = speed
            attrs[6][termios.VMIN] = 0
            attrs[6][termios.VTIME] = 0
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(fd)
            raise LinkError(f"{device} is not a serial device: {exc}") from None
        self.device = device
        self.baud = baud
        mavutil.mavfile.__init__(self, fd, device, source_system=source_system, source_component=source_component)

    def recv(self, n=None):
        try:
            return os.read(self.fd, 4096)
        except BlockingIOError:
            return b""
        except OSError:
            return b""

    def write(self, buf):
        data = bytes(buf)
        off = 0
        deadline = time.monotonic() + 0.05
        while off < len(data):
            try:
                off += os.write(self.fd, data[off:])
            except BlockingIOError:
                if time.monotonic() > deadline:
                    return off
                select.select([], [self.fd], [], 0.005)
            except OSError:
                return -1
        return off

    def close(self):
        try:
            os.close(self.fd)
        except OSError:
            pass


_NET_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


def serial_device(conn: str) -> tuple[str, int | None] | None:
    """(device, baud or None) of a serial ``conn``: DEVICE, DEVICE,BAUD (MAVProxy's form) or serial:...;
    None if ``conn`` is not a serial device. LinkError for a baud that is not a positive number."""
    if conn.startswith(_NET_PREFIXES):
        return None
    dev = conn[len("serial:"):] if conn.startswith("serial:") else conn
    baud = None
    if "," in dev:
        dev, _, text = dev.rpartition(",")
        if not text.isdigit() or int(text) <= 0:
            raise LinkError(f"connection '{conn}': expected DEVICE,BAUD with BAUD a positive number (e.g. "
                            f"/dev/ttyAMA0,921600), or the device alone with --baud")
        baud = int(text)
    if dev.startswith(("/dev/", "/tmp/")) or os.path.exists(dev) or conn.startswith("serial:"):
        return dev, baud
    return None


def open_connection(conn: str, baud: int = DEFAULT_BAUD):
    """pymavlink connection for ``conn``; raises LinkError with a clear message."""
    if conn.startswith(_NET_PREFIXES):
        parts = conn.split(":")
        if len(parts) != 3 or not parts[2].isdigit():
            raise LinkError(f"connection '{conn}': expected PREFIX:HOST:PORT, e.g. udpin:0.0.0.0:14550 or tcp:127.0.0.1:5760")
        try:
            return mavutil.mavlink_connection(conn, source_system=OUR_SYSID, source_component=OUR_COMPID,
                                              dialect="ardupilotmega", autoreconnect=False, retries=0)
        except OSError as exc:
            raise LinkError(f"connection '{conn}': {exc.strerror or exc}") from None
    serial = serial_device(conn)
    if serial is not None:
        dev, conn_baud = serial
        return _TermiosSerial(dev, conn_baud or baud, OUR_SYSID, OUR_COMPID)
    raise LinkError(
        f"connection '{conn}' not understood: use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial "
        f"device DEVICE[,BAUD] (e.g. /dev/ttyAMA0,921600; or --baud)"
    )


# --- the link ---------------------------------------------------------------------------------


class Link:
    """One MAVLink connection to one autopilot (target sysid/compid set from its heartbeat)."""

    def __init__(self, conn: str, baud: int = DEFAULT_BAUD, clock: Callable[[], float] = time.monotonic,
                 source=None, tlog_path: str | None = None):
        """``source``: a pymavlink ``mavfile`` to talk over instead of opening ``conn`` (a replayed
        recording: ``heliflight.bridge.replay``); ``tlog_path``: write every received message there."""
        self.conn_str = conn
        self._m = source if source is not None else open_connection(conn, baud)
        if tlog_path:
            self._m.setup_logfile(tlog_path)
        if isinstance(self._m, mavutil.mavtcp):  # pymavlink only prints on a closed TCP peer: make it an error
            self._m.handle_eof = self._m.handle_disconnect = self._closed_by_peer
        self._clock = clock
        self.target_system = 1
        self.target_component = 1
        self._hb_last = -math.inf
        self.sent = 0

    # -- receiving --
    def recv(self, timeout_s: float = 0.0) -> Message | None:
        """Next message, waiting up to ``timeout_s``; None on timeout."""
        deadline = self._clock() + timeout_s
        while True:
            try:
                msg = self._m.recv_msg()
            except (OSError, ConnectionError) as exc:
                raise LinkError(f"{self.conn_str}: connection lost ({exc})") from None
            if msg is not None:
                out = convert(msg)
                if out is not None:
                    return out
                continue
            remaining = deadline - self._clock()
            if remaining <= 0:
                return None
            self._m.select(min(remaining, 0.05))

    def _closed_by_peer(self) -> None:
        raise LinkError(f"{self.conn_str}: connection closed by the autopilot")

    def set_target(self, sysid: int, compid: int) -> None:
        self.target_system, self.target_component = sysid, compid

    # -- sending --
    def heartbeat_due(self, period_s: float = 1.0) -> bool:
        return self._clock() - self._hb_last >= period_s

    def send_heartbeat(self) -> None:
        """Our 1 Hz GCS heartbeat (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID)."""
        self._hb_last = self._clock()
        self._m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)

    def command_long(self, command: int, *params: float) -> None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self._m.mav.command_long_send(self.target_system, self.target_component, command, 0, *p)

    def request_message_interval(self, name: str, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval in us."""
        self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, MESSAGE_IDS[name], 1e6 / rate_hz)

    def stop_message(self, name: str) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL with interval -1: stop streaming ``name``."""
        self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, MESSAGE_IDS[name], -1.0)

    def request_param(self, name: str) -> None:
        self._m.mav.param_request_read_send(self.target_system, self.target_component, name.encode(), -1)

    def set_mode(self, flavour: str, name: str) -> None:
        """MAV_CMD_DO_SET_MODE (176) with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED."""
        main, sub = mode_number(flavour, name)
        self.command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def arm(self, arm: bool = True) -> None:
        self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)

    def takeoff(self, alt_param_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF; param7 is the flavour's altitude (ArduPilot: above home, PX4: AMSL)."""
        self.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_param_m)

    def _send_frame(self, packer: _FramePacker, *wire_values) -> bool:
        """Send one frame packed by ``packer`` (values in wire order); False if the link signs or
        speaks MAVLink 1 (then the caller sends through pymavlink)."""
        mav = self._m.mav
        if mav.signing.sign_outgoing or mavlink.WIRE_PROTOCOL_VERSION != "2.0" or mav.send_callback is not None:
            return False
        buf = packer.frame(mav, *wire_values)
        self._m.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        return True

    def send_rates(self, time_boot_ms: int, rates_frd_rad_s, thrust01: float) -> None:
        """SET_ATTITUDE_TARGET, type_mask 128 (ATTITUDE_IGNORE), body rates FRD rad/s, thrust 0..1."""
        p, q, r = (float(v) for v in rates_frd_rad_s)
        t_ms, thrust = int(time_boot_ms) & 0xFFFFFFFF, float(thrust01)
        mask = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
        if not self._send_frame(_SET_ATTITUDE_TARGET, t_ms, 1.0, 0.0, 0.0, 0.0, p, q, r, thrust,
                                self.target_system, self.target_component, mask):
            self._m.mav.set_attitude_target_send(t_ms, self.target_system, self.target_component, mask,
                                                 [1.0, 0.0, 0.0, 0.0], p, q, r, thrust)
        self.sent += 1

    def send_rc_override(self, pwm_us: dict[int, int]) -> None:
        """RC_CHANNELS_OVERRIDE: our channels set, others ignored (UINT16_MAX on 1-8, 0 on 9-18)."""
        chans = [65535] * 8 + [0] * 10
        for ch, v in pwm_us.items():
            chans[int(ch) - 1] = int(v)
        self._m.mav.rc_channels_override_send(self.target_system, self.target_component, *chans)
        self.sent += 1

    def release_rc_override(self, channels) -> None:
        """Hand our override channels back to the RC radio (value 0 = release)."""
        chans = [65535] * 8 + [0] * 10
        for ch in channels:
            chans[int(ch) - 1] = 0
        self._m.mav.rc_channels_override_send(self.target_system, self.target_component, *chans)

    def send_actuators_px4(self, servo_norm) -> None:
        """MAV_CMD_DO_SET_ACTUATOR (187): param1..4 = swash1, swash2, swash3, tail in [-1, 1], index 0."""
        v = [float(x) for x in servo_norm]
        self.command_long(mavlink.MAV_CMD_DO_SET_ACTUATOR, v[0], v[1], v[2], v[3], math.nan, math.nan, 0.0)
        self.sent += 1

    def send_position_target(self, time_boot_ms: int, pos_ned_m, vel_ned_m_s, acc_ned_m_s2, yaw_rad: float,
                             yaw_rate_rad_s: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED): position, velocity, acceleration, yaw."""
        x, y, z = (float(v) for v in pos_ned_m)
        vx, vy, vz = (float(v) for v in vel_ned_m_s)
        ax, ay, az = (float(v) for v in acc_ned_m_s2)
        t_ms, frame, yaw, yaw_rate = int(time_boot_ms) & 0xFFFFFFFF, mavlink.MAV_FRAME_LOCAL_NED, float(yaw_rad), float(yaw_rate_rad_s)
        if not self._send_frame(_SET_POSITION_TARGET_LOCAL_NED, t_ms, x, y, z, vx, vy, vz, ax, ay, az, yaw, yaw_rate,
                                0, self.target_system, self.target_component, frame):
            self._m.mav.set_position_target_local_ned_send(t_ms, self.target_system, self.target_component, frame, 0,
                                                           x, y, z, vx, vy, vz, ax, ay, az, yaw, yaw_rate)
        self.sent += 1

    # -- setup and servo-level output --
    def send_servo_pwm(self, pwm_by_ch: dict[int, int]) -> None:
        """SET_ACTUATOR_CONTROL_TARGET (139), group_mlx 0, controls[i] = PWM (us) of servo output i+1 for
        ``heliflight_act.lua``; channels not given are NaN (left to the autopilot's mixer)."""
        controls = [math.nan] * 8
        for ch, pwm in pwm_by_ch.items():
            if not 1 <= int(ch) <= 8:
                raise ValueError(f"servo channel {ch}: the Lua actuator path serves channels 1..8")
            controls[int(ch) - 1] = float(pwm)
        t_us = int(self._clock() * 1e6)
        if not self._send_frame(_SET_ACTUATOR_CONTROL_TARGET, t_us, *controls, 0, self.target_system,
                                self.target_component):
            self._m.mav.set_actuator_control_target_send(t_us, 0, self.target_system, self.target_component, controls)
        self.sent += 1

    def set_param(self, name: str, value: float, param_type: int = mavlink.MAV_PARAM_TYPE_REAL32) -> None:
        """PARAM_SET; the autopilot answers with PARAM_VALUE (its value after the write)."""
        self._m.mav.param_set_send(self.target_system, self.target_component, name.encode(), float(value),
                                   int(param_type))

    def request_param_list(self) -> None:
        self._m.mav.param_request_list_send(self.target_system, self.target_component)

    def request_autopilot_version(self) -> None:
        """MAV_CMD_REQUEST_MESSAGE (512) for AUTOPILOT_VERSION (148)."""
        self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def reboot(self) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (246), param1 = 1: reboot the autopilot."""
        self.command_long(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0)

    def send_ftp(self, payload: bytes) -> None:
        """FILE_TRANSFER_PROTOCOL (110) to the autopilot, target_network 0."""
        data = bytes(payload).ljust(251, b"\x00")[:251]
        self._m.mav.file_transfer_protocol_send(0, self.target_system, self.target_component, data)

    def close(self) -> None:
        try:
            if self._m.logfile is not None:
                self._m.logfile.close()
            self._m.close()
        except OSError:
            pass


# --- MAVLink 2 signing (MAVLink spec "Message Signing") -------------------------------------------
# A separate block: the bridge's Link stays as it is; ``enable_signing`` switches one on.

SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00 UTC; timestamps count 10 us from here
ACCEPT_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})  # as ArduPilot


def signing_timestamp_now() -> int:
    """Now as a signing timestamp (10 us units since 2015-01-01)."""
    return int(max(time.time() - SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


class _ClockSigning(mavlink.MAVLinkSigning):
    """pymavlink's signing state with a timestamp that never falls behind the wall clock: the
    spec asks for the current time (pymavlink only adds 1 per packet after the first)."""

    @property
    def timestamp(self) -> int:
        return max(self._timestamp, signing_timestamp_now()) if self.secret_key else self._timestamp

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._timestamp = int(value)


def enable_signing(link: Link, key: bytes, link_id: int = 0) -> None:
    """Sign every message ``link`` sends with ``key`` and drop received messages that are not
    signed with it (RADIO_STATUS/RADIO excepted, as ArduPilot does) or whose timestamp does not
    advance (replay)."""
    if len(key) != 32:
        raise LinkError(f"signing key must be 32 bytes, got {len(key)}")
    mav = link._m.mav
    state = _ClockSigning()
    state.secret_key = bytes(key)
    state.sign_outgoing = True
    state.link_id = link_id & 0xFF
    state.timestamp = signing_timestamp_now()
    state.allow_unsigned_callback = lambda _mav, msg_id: msg_id in ACCEPT_UNSIGNED
    mav.signing = state


def send_setup_signing(link: Link, key: bytes, initial_timestamp: int | None = None) -> None:
    """SETUP_SIGNING (256) to the link's target: ``key`` (32 bytes; all zero with timestamp 0
    turns signing off) and the initial timestamp (default: now)."""
    if len(key) != 32:
        raise LinkError(f"signing key must be 32 bytes, got {len(key)}")
    ts = signing_timestamp_now() if initial_timestamp is None else int(initial_timestamp)
    link._m.mav.setup_signing_send(link.target_system, link.target_component, list(key), ts)


def signing_counts(link: Link) -> dict[str, int]:
    """pymavlink's counters of received messages: signed, good, bad, unsigned, rejected."""
    s = link._m.mav.signing
    return {"signed": s.sig_count, "good": s.goodsig_count, "bad": s.badsig_count,
            "unsigned": s.unsigned_count, "rejected": s.reject_count}
