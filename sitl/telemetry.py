"""Telemetry: MAVLink message builders from the engine state, and per-link stream rates.

Default rates approximate the real flavours: ArduPilot's SRx_ stream defaults as MAVProxy sets
them (4 Hz attitude/position, 2 Hz status), PX4's "onboard" MAVLink mode (attitude 100 Hz class
streams scaled down to what a Python bridge reads: 50 Hz attitude, 30 Hz local position; HOME_POSITION
0.5 Hz as PX4 streams it). ArduPilot sends HOME_POSITION on request and to every link on arming.
Every rate is per link and changeable with MAV_CMD_SET_MESSAGE_INTERVAL (up to 400 Hz) or, in the
ArduPilot flavour, REQUEST_DATA_STREAM.
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from heliflight.frames import quaternion_from_euler
from sitl.ardupilot import RC_CHANCOUNT, RC_RSSI

M = mavlink
MAX_RATE_HZ = 400.0

DEFAULT_RATES_HZ = {
    "ardupilot": {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 2.0, M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 4.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 4.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 4.0, M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 2.0, M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    },
    "px4": {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 50.0, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
        M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 1.0,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0, M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.5, M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    },
}

# ArduPilot REQUEST_DATA_STREAM groups (GCS_MAVLink stream ids) -> messages we send
DATA_STREAMS = {
    1: (M.MAVLINK_MSG_ID_HIGHRES_IMU,),  # RAW_SENSORS
    2: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_MISSION_CURRENT),  # EXTENDED_STATUS
    3: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),  # RC_CHANNELS
    6: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),  # POSITION
    10: (M.MAVLINK_MSG_ID_ATTITUDE,),  # EXTRA1
    11: (M.MAVLINK_MSG_ID_VFR_HUD,),  # EXTRA2
    12: (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, M.MAVLINK_MSG_ID_RPM),  # EXTRA3
}


class StreamTable:
    """Per-link message intervals and due times, in simulation microseconds.

    ArduPilot flavour: a new interval for a message that is streaming takes effect after the send
    already scheduled, as the firmware's deferred-message buckets do (GCS_Common.cpp: the bucket
    being waited for is sent before the next is chosen; measured on the 4.5.7 firmware: 4 Hz ->
    200 Hz gives the next sample 210-230 ms later). PX4 flavour: at once."""

    def __init__(self, flavour: str):
        self.flavour = flavour
        self.interval_us: dict[int, int] = {}
        self.next_us: dict[int, int] = {}
        self._after_scheduled = flavour == "ardupilot"
        for mid, hz in DEFAULT_RATES_HZ[flavour].items():
            self.set_rate(mid, hz, 0)

    def set_rate(self, msg_id: int, hz: float, now_us: int) -> None:
        if hz <= 0:
            self.interval_us.pop(msg_id, None)
            self.next_us.pop(msg_id, None)
            return
        iv = max(int(round(1e6 / min(hz, MAX_RATE_HZ))), int(1e6 / MAX_RATE_HZ))
        self.interval_us[msg_id] = iv
        scheduled = self.next_us.get(msg_id)
        self.next_us[msg_id] = scheduled if self._after_scheduled and scheduled is not None and scheduled > now_us \
            else now_us

    def set_interval(self, msg_id: int, interval_us: float, now_us: int) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else the interval."""
        if interval_us == 0:
            self.set_rate(msg_id, DEFAULT_RATES_HZ[self.flavour].get(msg_id, 0.0), now_us)
        elif interval_us < 0:
            self.set_rate(msg_id, 0.0, now_us)
        else:
            self.set_rate(msg_id, 1e6 / interval_us, now_us)

    def get_interval_us(self, msg_id: int) -> int:
        return self.interval_us.get(msg_id, -1)

    def due(self, now_us: int) -> list[int]:
        out = []
        for mid, t in self.next_us.items():
            if now_us >= t:
                iv = self.interval_us[mid]
                nxt = t + iv
                self.next_us[mid] = nxt if nxt > now_us else now_us + iv  # no burst after a stall
                out.append(mid)
        return out


def _i(v: float, lo: int, hi: int) -> int:
    return int(min(max(round(v), lo), hi))


class TelemetryBuilder:
    """Builds each message from the engine; ``build(msg_id, mav)`` -> message or None."""

    def __init__(self, engine):
        self.e = engine
        self.builders = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self.highres_imu,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output_raw,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
            M.MAVLINK_MSG_ID_RC_CHANNELS_RAW: self.rc_channels_raw,
            M.MAVLINK_MSG_ID_RPM: self.rpm,
            M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status_report,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
        }

    def supported(self, msg_id: int) -> bool:
        return msg_id in self.builders

    def build(self, msg_id: int, mav):
        fn = self.builders.get(msg_id)
        return None if fn is None else fn(mav)

    # -- helpers ----------------------------------------------------------------------------

    @property
    def _ms(self) -> int:
        return (self.e.t_us // 1000) & 0xFFFFFFFF

    def _tel(self):
        return self.e.sensors.telemetry() or self.e.est

    def _ekf(self, phase: str) -> bool:
        """ArduPilot flavour: has the EKF warm-up reached ``phase`` (gps, home, position)?"""
        ap = self.e.autopilot
        if not ap.ardupilot:
            return True
        return {"gps": ap.ekf.gps_fix, "home": ap.ekf.home_set, "position": ap.ekf.position_ok}[phase](self.e.t_us)

    # -- builders ---------------------------------------------------------------------------

    def heartbeat(self, mav):
        ap = self.e.autopilot
        autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA if ap.ardupilot else M.MAV_AUTOPILOT_PX4
        return mav.heartbeat_encode(M.MAV_TYPE_HELICOPTER, autopilot, ap.base_mode(), ap.mode, ap.system_status(), 3)

    def sys_status(self, mav):
        """Sensor bits as the firmware sets them (ArduPilot GCS.cpp update_sensor_status_flags):
        GEOFENCE healthy while no fence is breached (present/enabled only with a fence; a GCS reads
        present-but-unhealthy as a breach); PREARM_CHECK present, enabled unless ARMING_CHECK is 0,
        healthy when armed or the checks pass (MAVSDK's ``is_armable``)."""
        s = M
        present = (s.MAV_SYS_STATUS_SENSOR_3D_GYRO | s.MAV_SYS_STATUS_SENSOR_3D_ACCEL | s.MAV_SYS_STATUS_SENSOR_3D_MAG
                   | s.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | s.MAV_SYS_STATUS_SENSOR_GPS
                   | s.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | s.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | s.MAV_SYS_STATUS_SENSOR_YAW_POSITION | s.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | s.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | s.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                   | s.MAV_SYS_STATUS_AHRS | s.MAV_SYS_STATUS_SENSOR_BATTERY)
        enabled, health = present, present | s.MAV_SYS_STATUS_GEOFENCE
        present |= s.MAV_SYS_STATUS_PREARM_CHECK
        if int(self.e.autopilot.params.get("ARMING_CHECK", 1)):
            enabled |= s.MAV_SYS_STATUS_PREARM_CHECK
            health |= s.MAV_SYS_STATUS_PREARM_CHECK  # the SITL's pre-arm checks always pass
        return mav.sys_status_encode(present, enabled, health, 150, 22200, 1200, 90, 0, 0, 0, 0, 0, 0)

    def attitude(self, mav):
        s = self._tel()
        return mav.attitude_encode(self._ms, *s.euler_rad, *s.rates_frd_rad_s)

    def attitude_quaternion(self, mav):
        s = self._tel()
        q = quaternion_from_euler(*s.euler_rad)
        return mav.attitude_quaternion_encode(self._ms, *(float(v) for v in q), *s.rates_frd_rad_s, [0.0] * 4)

    def local_position_ned(self, mav):
        if not self._ekf("position"):  # the firmware sends none before a position estimate
            return None
        s = self._tel()
        return mav.local_position_ned_encode(self._ms, *s.pos_ned_m, *s.vel_ned_m_s)

    def global_position_int(self, mav):
        s = self._tel()
        lat, lon, alt = self.e.global_position(s.pos_ned_m)
        if not self._ekf("gps"):  # the firmware: lat/lon 0 until the first GPS fix
            lat, lon = 0.0, 0.0
        hdg = _i(math.degrees(s.euler_rad[2]) % 360.0 * 100, 0, 35999)
        v = s.vel_ned_m_s
        return mav.global_position_int_encode(
            self._ms, _i(lat * 1e7, -900000000, 900000000), _i(lon * 1e7, -1800000000, 1800000000),
            _i(alt * 1000, -2**31, 2**31 - 1), _i(-s.pos_ned_m[2] * 1000, -2**31, 2**31 - 1),
            _i(v[0] * 100, -32768, 32767), _i(v[1] * 100, -32768, 32767), _i(v[2] * 100, -32768, 32767), hdg)

    def highres_imu(self, mav):
        s = self._tel()
        _, _, alt = self.e.global_position(s.pos_ned_m)
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return mav.highres_imu_encode(self.e.t_us, *s.accel_frd_m_s2, *s.rates_frd_rad_s, 0.21, 0.0, 0.43,
                                      pressure_hpa, 0.0, alt, 25.0, 0x1FFF)

    def servo_output_raw(self, mav):
        ch = [0] * 16
        for c, v in self.e.pwm_us.items():
            ch[c - 1] = v
        return mav.servo_output_raw_encode(self.e.t_us & 0xFFFFFFFF, 0, *ch)

    def gps_raw_int(self, mav):
        if not self._ekf("gps"):  # no fix yet: as the firmware before its GPS is detected
            return mav.gps_raw_int_encode(0, 0, 0, 0, 0, 65535, 65535, 0, 0, 0)
        s = self._tel()
        lat, lon, alt = self.e.global_position(s.pos_ned_m)
        rtk = self.e.cfg.noise != "gnss"
        v = s.vel_ned_m_s
        cog = _i(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100, 0, 35999)
        return mav.gps_raw_int_encode(self.e.t_us, 6 if rtk else 3, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                      70 if rtk else 120, 100 if rtk else 200, _i(math.hypot(v[0], v[1]) * 100, 0, 65534),
                                      cog, 18)

    def vfr_hud(self, mav):
        s = self._tel()
        v = s.vel_ned_m_s
        _, _, alt = self.e.global_position(s.pos_ned_m)
        throttle = _i(100 * self.e.amap.thrust01_from_dcol(self.e.u_plant[0]), 0, 100)
        hdg = _i(math.degrees(s.euler_rad[2]) % 360.0, 0, 359)
        return mav.vfr_hud_encode(math.hypot(v[0], v[1]), math.hypot(v[0], v[1]), hdg, throttle, alt, -v[2])

    def extended_sys_state(self, mav):
        ap = self.e.autopilot
        landed = M.MAV_LANDED_STATE_ON_GROUND if ap.landed else M.MAV_LANDED_STATE_IN_AIR
        return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def home_position(self, mav):
        if not self._ekf("home"):  # none until the EKF origin (and home) is set
            return None
        lat, lon, alt = self.e.cfg.home
        return mav.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 0.0, 0.0, 0.0,
                                        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.e.t_us)

    def rc_channels(self, mav):
        """RC inputs as the flight code sees them (ArduPilot: SITL defaults + overrides, 16 ch, rssi 255)."""
        ap = self.e.autopilot
        if not ap.ardupilot:
            return None
        ch = ap.rc.channels_us(ap.t_us, ap.params["RC_OVERRIDE_TIME"])
        return mav.rc_channels_encode(self._ms, RC_CHANCOUNT, *ch, RC_RSSI)

    def rc_channels_raw(self, mav):
        """Accepted for streaming but never sent on a MAVLink 2 link, as the firmware."""
        return None

    def rpm(self, mav):
        ap = self.e.autopilot
        if not ap.ardupilot:
            return None
        return mav.rpm_encode(float(ap.rotor.rpm), -1.0)

    def ekf_status_report(self, mav):
        ap = self.e.autopilot
        if not ap.ardupilot:
            return None
        return mav.ekf_status_report_encode(ap.ekf.flags(self.e.t_us), 0.008, 0.005, 0.017, 0.019, 0.0)

    def autopilot_version(self, mav):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
        caps |= (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST if self.e.autopilot.ardupilot
                 else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255 if self.e.autopilot.ardupilot else (1 << 24) | (14 << 16) | 255
        return mav.autopilot_version_encode(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)

    def mission_current(self, mav):
        st = self.e.autopilot.mission_store
        if st is None:
            return None
        from sitl.mission import mission_current

        return mission_current(st, mav)
