"""What the bridge knows of the autopilot besides the state estimate: EKF, GPS, home, landed state,
RC inputs, servo outputs, rotor speed and the autopilot's recent words (STATUSTEXT).

Pure bookkeeping: ``on_message`` stores each typed message (``heliflight.bridge.link``) with its
receive time; the start-up and safety code ask questions of it. No I/O.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from heliflight.bridge.link import (
    EkfStatus, ExtendedSysState, GpsRaw, HomePosition, RcChannels, Rpm, ServoOutputRaw, StatusText, SysStatus,
)

# EKF_STATUS_FLAGS (MAVLink ardupilotmega.xml)
EKF_ATTITUDE, EKF_VEL_HORIZ, EKF_VEL_VERT, EKF_POS_HORIZ_REL, EKF_POS_HORIZ_ABS = 1, 2, 4, 8, 16
EKF_POS_VERT_ABS, EKF_CONST_POS_MODE, EKF_UNINITIALIZED, EKF_GPS_GLITCHING = 32, 128, 1024, 32768
EKF_NEEDED = {EKF_ATTITUDE: "attitude", EKF_VEL_HORIZ: "horizontal velocity", EKF_VEL_VERT: "vertical velocity",
              EKF_POS_HORIZ_ABS: "absolute horizontal position", EKF_POS_VERT_ABS: "vertical position"}
EKF_BAD = {EKF_CONST_POS_MODE: "constant-position mode (no GPS yet)", EKF_UNINITIALIZED: "not initialised",
           EKF_GPS_GLITCHING: "GPS glitching"}
GPS_FIX_3D = 3
SENSOR_RC_RECEIVER = 0x10000  # MAV_SYS_STATUS_SENSOR_RC_RECEIVER
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4
LANDED_NAMES = {0: "undefined", 1: "on the ground", 2: "in the air", 3: "taking off", 4: "landing"}


def ekf_problems(flags: int) -> list[str]:
    """What an EKF_STATUS_REPORT flag set lacks for position flight (empty = usable)."""
    missing = [name for bit, name in EKF_NEEDED.items() if not flags & bit]
    bad = [name for bit, name in EKF_BAD.items() if flags & bit]
    return ([f"no {', '.join(missing)}"] if missing else []) + bad


@dataclass
class VehicleStatus:
    """Latest of each status message, with its receive time (monotonic s)."""

    ekf_flags: int | None = None
    gps: GpsRaw | None = None
    home: HomePosition | None = None
    rc: RcChannels | None = None
    rc_rx_s: float = -math.inf
    landed_state: int | None = None
    rpm: deque = field(default_factory=lambda: deque(maxlen=64))  # (rx_s, rpm1)
    sys_status: SysStatus | None = None
    servo: tuple[float, tuple[int, ...]] | None = None  # (rx_s, SERVO_OUTPUT_RAW pwm of channels 1..16)
    texts: deque = field(default_factory=lambda: deque(maxlen=32))  # (rx_s, severity, text)

    def on_message(self, msg, now_s: float) -> bool:
        """Store a status message; False if ``msg`` is not one of ours."""
        if isinstance(msg, EkfStatus):
            self.ekf_flags = msg.flags
        elif isinstance(msg, GpsRaw):
            self.gps = msg
        elif isinstance(msg, HomePosition):
            self.home = msg
        elif isinstance(msg, RcChannels):
            self.rc, self.rc_rx_s = msg, now_s
        elif isinstance(msg, ExtendedSysState):
            self.landed_state = msg.landed_state
        elif isinstance(msg, Rpm):
            self.rpm.append((now_s, msg.rpm1))
        elif isinstance(msg, SysStatus):
            self.sys_status = msg
        elif isinstance(msg, ServoOutputRaw):
            self.servo = (now_s, msg.pwm_us)
        elif isinstance(msg, StatusText):
            self.texts.append((now_s, msg.severity, msg.text))
        else:
            return False
        return True

    def texts_since(self, t_s: float) -> list[str]:
        return [text for rx, _, text in self.texts if rx >= t_s]

    def rc_pwm(self, channel: int) -> int | None:
        """PWM the autopilot reads on ``channel`` (1-based), None if unknown."""
        if self.rc is None or not 1 <= channel <= len(self.rc.pwm_us):
            return None
        v = self.rc.pwm_us[channel - 1]
        return v if v > 0 else None

    def rc_receiver_healthy(self) -> bool | None:
        """SYS_STATUS says an RC receiver is present and healthy (None if not reported)."""
        s = self.sys_status
        if s is None or not s.present & SENSOR_RC_RECEIVER:
            return None
        return bool(s.health & SENSOR_RC_RECEIVER)

    def rotor_speed_steady(self, now_s: float, window_s: float = 1.0, tol: float = 0.01) -> bool | None:
        """Rotor speed (RPM message) has stayed within ``tol`` of its mean for ``window_s``; None: no RPM data."""
        recent = [r for t, r in self.rpm if t >= now_s - window_s]
        if not self.rpm or now_s - self.rpm[-1][0] > window_s:
            return None
        if len(recent) < 2 or self.rpm[0][0] > now_s - window_s:
            return False
        mean = sum(recent) / len(recent)
        return mean > 0 and max(abs(r - mean) for r in recent) <= tol * mean
