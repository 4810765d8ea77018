"""The SITL's parameters: one table (type, range, unit, default per flavour) and the wire encoding.

Ranges, units and storage types are the firmware's own metadata: ArduPilot 4.5.7 ``@Range``/
``@Values``/``@Bitmask`` comments and ``AP_Int8/16/32``/``AP_Float`` members (ArduCopter/Parameters.cpp
and .h, AC_WPNav.cpp, AP_MotorsHeli_Single.cpp, AP_MotorsHeli_RSC.cpp, AP_Scripting.cpp,
RC_Channels_VarInfo.h, AP_Arming.cpp); PX4 from its parameter reference (``@min``/``@max``).

Wire encoding (MAVLink parameter protocol, "Parameter Encoding"):
- ArduPilot: C-cast. ``param_value`` is the number as a float whatever the type; the autopilot
  advertises ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``.
- PX4: byte-wise. An INT32 parameter's 4 bytes are copied into the float field (PX4
  ``mavlink_parameters.cpp`` copies the union), so 1 travels as the float with bit pattern
  0x00000001; PX4 advertises ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`` and MAVSDK/QGC
  decode on that basis.
PARAM_SET with a value outside the range, a fraction for an integer, NaN/inf or (PX4) an integer
sent as a float is refused: the value stays, the current PARAM_VALUE and a STATUSTEXT go back.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

# MAV_PARAM_TYPE (MAVLink common.xml)
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9
INT_TYPES = frozenset({1, INT8, 3, INT16, 5, INT32})  # UINT8, INT8, UINT16, INT16, UINT32, INT32


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: MAV_PARAM_TYPE, default, inclusive range, unit ('' = none), meaning."""

    name: str
    mav_type: int
    default: float
    min: float
    max: float
    unit: str = ""
    doc: str = ""

    @property
    def is_int(self) -> bool:
        return self.mav_type != REAL32

    def problem(self, value: float) -> str | None:
        """Why ``value`` cannot be stored (None if it can)."""
        if not math.isfinite(value):
            return "not a finite number"
        if self.is_int and value != int(value):
            return f"integer, got {value:g}"
        if not self.min <= value <= self.max:
            return f"range {self.min:g}..{self.max:g}{' ' + self.unit if self.unit else ''}, got {value:g}"
        return None


def _p(name: str, mav_type: int, default: float, lo: float, hi: float, unit: str = "", doc: str = "") -> ParamSpec:
    spec = ParamSpec(name, mav_type, float(default), float(lo), float(hi), unit, doc)
    assert spec.problem(spec.default) is None, name
    return spec


_BITS32 = (0, 2**31 - 1)
ARDUPILOT = (
    _p("SYSID_THISMAV", INT16, 1, 1, 255, doc="MAVLink system id"),
    _p("SYSID_MYGCS", INT16, 255, 1, 255, doc="GCS system id (failsafe, RC override)"),
    _p("FRAME_CLASS", INT8, 6, 0, 17, doc="6 = Heli"),
    _p("SIM_SPEEDUP", REAL32, 1.0, 0.01, 1000.0, doc="as the firmware's SITL: exists only in a simulator"),
    _p("GUID_TIMEOUT", REAL32, 3.0, 0.1, 5.0, "s", "guided rate/attitude/velocity setpoint timeout"),
    _p("GUID_OPTIONS", INT32, 0, *_BITS32, doc="bitmask; bit 3 (8): thrust is thrust"),
    _p("FS_GCS_ENABLE", INT8, 0, 0, 7, doc="0 off, 1 RTL, 5 land, ..."),
    _p("FS_GCS_TIMEOUT", REAL32, 5.0, 2.0, 120.0, "s"),
    _p("WPNAV_SPEED", REAL32, 500.0, 20.0, 2000.0, "cm/s"),
    _p("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0, "cm/s"),
    _p("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0, "cm/s"),
    _p("WPNAV_RADIUS", REAL32, 200.0, 5.0, 1000.0, "cm", "waypoint acceptance radius"),
    _p("CIRCLE_RADIUS", REAL32, 1000.0, 0.0, 200000.0, "cm"),
    _p("CIRCLE_RATE", REAL32, 20.0, -90.0, 90.0, "deg/s"),
    _p("LAND_SPEED", INT16, 50, 30, 200, "cm/s"),
    _p("PILOT_SPEED_UP", INT16, 250, 50, 500, "cm/s"),
    _p("PILOT_SPEED_DN", INT16, 0, 0, 500, "cm/s", "0 = PILOT_SPEED_UP"),
    _p("H_SW_TYPE", INT8, 3, 0, 5, doc="0 H3 generic, 1 H1, 2 H3_140, 3 H3_120, 4 H4_90, 5 H4_45"),
    _p("H_RSC_RUNUP_TIME", INT8, 10, 0, 60, "s"),
    _p("RC_OVERRIDE_TIME", REAL32, 3.0, -1.0, 120.0, "s", "-1 never times out, 0 disables overrides"),
    _p("SCR_ENABLE", INT8, 0, 0, 1, doc="1 = Lua scripts"),
    _p("HFA_TIMEOUT_MS", REAL32, 100.0, 20.0, 1000.0, "ms",
       "heliflight actuator Lua script: setpoint timeout (scripting parameters are floats)"),
    _p("ARMING_CHECK", INT32, 1, *_BITS32, doc="bitmask; 0 = no checks, 1 = all"),
    _p("DISARM_DELAY", INT8, 10, 0, 127, "s", "auto-disarm after landing / arming with the interlock off"),
    _p("H_RSC_RAMP_TIME", INT8, 1, 0, 60, "s", "rotor throttle ramp"),
    _p("H_RSC_SETPOINT", INT16, 66, 0, 100, "%", "rotor governor setpoint (copter-heli.parm: 66)"),
    _p("H_RSC_CRITICAL", INT16, 50, 0, 100, "%", "rotor speed below which run-up is lost"),
    _p("H_RSC_MODE", INT8, 2, 1, 4, doc="1 passthrough, 2 setpoint, 3 throttle curve, 4 governor"),
    _p("PILOT_ACCEL_Z", INT16, 250, 50, 500, "cm/s/s"),
    _p("PILOT_Y_RATE", REAL32, 202.5, 1.0, 360.0, "deg/s"),
    _p("THR_DZ", INT16, 100, 0, 300, "PWM", "collective stick dead band around mid"),
    _p("LOIT_SPEED", REAL32, 3000.0, 20.0, 3500.0, "cm/s"),
    _p("ANGLE_MAX", INT16, 3000, 1000, 8000, "cdeg"),
    _p("RPM1_TYPE", INT8, 10, 0, 20, doc="10 = SITL rotor speed"),
    *(_p(f"RCMAP_{axis}", INT8, ch, 1, 16, doc=f"RC input channel of {axis.lower()}")
      for axis, ch in (("ROLL", 1), ("PITCH", 2), ("THROTTLE", 3), ("YAW", 4))),
    *(_p(f"RC{ch}_{key}", INT16, val, 800, 2200, "PWM") for ch in range(1, 9)
      for key, val in (("MIN", 1000), ("MAX", 2000), ("TRIM", 1500))),
    *(_p(f"RC{ch}_DZ", INT16, dz, 0, 200, "PWM") for ch, dz in ((1, 20), (2, 20), (3, 10), (4, 15))),
    *(_p(f"RC{ch}_REVERSED", INT8, 0, 0, 1) for ch in range(1, 17)),
    *(_p(f"RC{ch}_OPTION", INT16, 32 if ch == 8 else 0, 0, 500, doc="aux function; 32 = motor interlock")
      for ch in range(1, 17)),
    *(_p(f"SERVO{ch}_FUNCTION", INT16, fn, -1, 200, doc="output function: 33-35 swash, 36 tail, 31 rotor (heli)")
      for ch, fn in ((1, 33), (2, 34), (3, 35), (4, 36), (5, 0), (6, 0), (7, 0), (8, 31))),
)
PX4 = (
    _p("MAV_SYS_ID", INT32, 1, 1, 250, doc="MAVLink system id"),
    _p("SYSID_MYGCS", INT32, 255, 1, 255, doc="GCS system id (SITL: whose heartbeat counts)"),
    _p("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "s", "offboard setpoint loss timeout"),
    _p("COM_OBL_RC_ACT", INT32, 0, 0, 7, doc="offboard loss: 0 position, 4 land, 5 hold, ..."),
    _p("NAV_DLL_ACT", INT32, 0, 0, 6, doc="GCS link loss: 0 off, 1 hold, 2 RTL, 3 land, ..."),
    _p("COM_DL_LOSS_T", REAL32, 10.0, 5.0, 300.0, "s"),
    _p("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 10000.0, "m", "take-off height above home"),
    _p("MPC_XY_CRUISE", REAL32, 5.0, 3.0, 20.0, "m/s"),
    _p("MPC_Z_VEL_MAX_UP", REAL32, 2.5, 0.5, 8.0, "m/s"),
    _p("MPC_LAND_SPEED", REAL32, 0.5, 0.1, 4.0, "m/s"),
    _p("NAV_ACC_RAD", REAL32, 2.0, 0.05, 200.0, "m", "waypoint acceptance radius"),
    *(_p(f"PWM_MAIN_FUNC{i}", INT32, 0, 0, 2000, doc="output function: 301-304 = Offboard Actuator Set 1-4")
      for i in range(1, 9)),
)
TABLES: dict[str, dict[str, ParamSpec]] = {
    "ardupilot": {p.name: p for p in ARDUPILOT},
    "px4": {p.name: p for p in PX4},
}
BYTEWISE = {"ardupilot": False, "px4": True}


def defaults(flavour: str) -> dict[str, float]:
    return {name: spec.default for name, spec in TABLES[flavour].items()}


def _int_bits_to_float(v: int) -> float:
    return struct.unpack("<f", struct.pack("<i", v))[0]


def _float_bits_to_int(v: float) -> int:
    return struct.unpack("<i", struct.pack("<f", v))[0]


def encode(flavour: str, name: str, value: float) -> tuple[float, int]:
    """(param_value, param_type) for a PARAM_VALUE of ``name`` = ``value``."""
    spec = TABLES[flavour][name]
    if spec.is_int and BYTEWISE[flavour]:
        return _int_bits_to_float(int(value)), spec.mav_type
    return float(value), spec.mav_type


def decode(flavour: str, name: str, param_value: float, param_type: int) -> tuple[float | None, str | None]:
    """The number a PARAM_SET carries for ``name`` -> (value, None) or (None, why not)."""
    spec = TABLES[flavour][name]
    if spec.is_int and BYTEWISE[flavour]:
        if param_type not in INT_TYPES:
            return None, f"is INT32: send it byte-wise with an integer param_type, got type {param_type}"
        return float(_float_bits_to_int(param_value)), None
    return float(param_value), None
