"""PX4 specifics of start-up and hand-back.

- OFFBOARD is accepted only while setpoints stream at > 2 Hz: the bridge streams for
  ``px4_prestream_s`` before requesting it.
- NAV_TAKEOFF param7 is an AMSL altitude (MAV_CMD_NAV_TAKEOFF in PX4's Commander/Navigator):
  the bridge sends home AMSL + the requested height.
- No motor interlock; HOLD (AUTO.LOITER) holds position without sticks, so it is the default fallback.
"""
from __future__ import annotations

from heliflight.bridge.session import BridgeError, Session
from heliflight.bridge.vehicle import GPS_FIX_3D

NAME = "PX4"
TAKEOVER_MODE = "OFFBOARD"
STATUS_STREAMS_HZ = {"GPS_RAW_INT": 1.0, "HOME_POSITION": 1.0, "EXTENDED_SYS_STATE": 4.0, "SYS_STATUS": 1.0}


def startup_params(output: str, virtual_rc: bool = False) -> list[str]:
    return []


def simulator_evidence(params: dict[str, float | None]) -> str | None:
    raise BridgeError("--virtual-rc is for ArduPilot's motor interlock and sticks; PX4 needs none")


def estimate_problems(s: Session, since_request_s: float) -> list[str]:
    v = s.vehicle
    out = []
    if v.gps is not None and v.gps.fix_type < GPS_FIX_3D:
        out.append(f"GPS fix type {v.gps.fix_type} ({v.gps.satellites} satellites), need 3D")
    if not s.estimator.ready:
        out.append("no ATTITUDE and LOCAL_POSITION_NED yet")
    return out


def flight_estimate_problem(s: Session) -> str | None:
    """In flight: the GPS fix (PX4 sends no EKF_STATUS_REPORT)."""
    g = s.vehicle.gps
    return f"GPS fix type {g.fix_type} ({g.satellites} satellites)" if g is not None and g.fix_type < GPS_FIX_3D else None


def takeoff_param_m(s: Session, height_m: float) -> float:
    """AMSL altitude of ``height_m`` above home (PX4 reads NAV_TAKEOFF param7 as AMSL)."""
    if s.vehicle.home is None:
        raise BridgeError("take-off on PX4 needs the home position (HOME_POSITION) for its AMSL altitude; none received")
    return s.vehicle.home.alt_amsl_m + height_m


def pilot_for(s: Session, cfg, params: dict[str, float | None]) -> None:
    if cfg.virtual_rc:
        raise BridgeError("--virtual-rc is for ArduPilot's motor interlock and sticks; PX4 needs none")
    return None


def choose_fallback(s: Session, cfg, params: dict[str, float | None], pilot: None) -> tuple[str, str]:
    requested = cfg.fallback_mode
    if requested in ("auto", "HOLD", "LOITER"):
        return "HOLD", "HOLD (AUTO.LOITER): holds position without sticks"
    return requested, f"{requested}: as requested"


def before_arm(s: Session, cfg, pilot: None) -> None:
    """PX4 arms in its current mode and takes off in its own (AUTO.TAKEOFF)."""


def run_up(pilot: None) -> None:
    """No motor interlock."""


def before_takeoff(s: Session, cfg) -> None:
    """NAV_TAKEOFF switches to AUTO.TAKEOFF itself."""


def prestream_s(cfg) -> float:
    return float(cfg.px4_prestream_s)


def check_output_path(bridge) -> None:
    """Servo norms go through MAV_CMD_DO_SET_ACTUATOR: no script to check."""
