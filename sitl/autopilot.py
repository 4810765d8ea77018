"""The simulated autopilot: modes, arming, parameters, setpoints, failsafes (no I/O).

Driven by the server: message handlers take plain values (already decoded from MAVLink) and
``step(t_us, est)`` returns the input command [dcol, dlon, dlat, dped] (rad from trim) that the
simulator mixes into servo outputs. Events for STATUSTEXT are queued in ``events``.

Flavours (wire semantics of the SITL <-> bridge contract):
- ArduPilot (ArduCopter TradHeli): custom_mode STABILIZE 0, ACRO 1, ALT_HOLD 2, GUIDED 4, LOITER 5,
  RTL 6, LAND 9. Setpoints act in GUIDED; rate/attitude/velocity/actuator streams older than
  GUID_TIMEOUT -> hold position, still GUIDED (a position target persists, as in ArduCopter).
  SET_ATTITUDE_TARGET thrust is a climb rate (0.5 = hold) unless GUID_OPTIONS bit 3 (8) is set.
- PX4: custom_mode = main << 16 | sub << 24. OFFBOARD is refused unless a setpoint arrived
  within COM_OF_LOSS_T; no setpoint for COM_OF_LOSS_T -> COM_OBL_RC_ACT (no RC in SITL: hold = AUTO.LOITER,
  4 = land). Takeoff altitude (param7) is AMSL as in PX4 (NaN -> MIS_TAKEOFF_ALT above home).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from heliflight.frames import euler_from_quaternion
from sitl import mission as sitl_mission
from sitl import params as sitl_params
from sitl.apcontrol import ApController
from sitl.ardupilot import (HELIFLIGHT_SETUP, HFA_PARAMS, INTERLOCK_CH, EkfWarmup, LuaActuators,
                            RcInputs, Rotor, climb_rate_from_throttle_m_s, stick_from_pwm, switch_position)

ARDUPILOT_MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                   "CIRCLE": 7, "LAND": 9}


def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


PX4_MODES = {
    "MANUAL": px4_mode(1), "ALTCTL": px4_mode(2), "POSCTL": px4_mode(3),
    "AUTO.TAKEOFF": px4_mode(4, 2), "AUTO.LOITER": px4_mode(4, 3), "AUTO.MISSION": px4_mode(4, 4),
    "AUTO.RTL": px4_mode(4, 5),
    "AUTO.LAND": px4_mode(4, 6), "ACRO": px4_mode(5), "OFFBOARD": px4_mode(6), "STABILIZED": px4_mode(7),
}
FLAVOURS = ("ardupilot", "px4")
RATE_LOOPS = ("firmware", "fast")

# MAV_RESULT, MAV_SEVERITY, MAV_STATE, MAV_MODE_FLAG values (MAVLink common.xml)
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6
GPS_MODES = ("GUIDED", "LOITER", "RTL")  # ArduCopter modes with requires_GPS() among ours
SCRIPT_START_S = 2.0  # boot to the Lua script running (assumed; scripting loads after the vehicle is up)
PREARM_DISPLAY_S = 30.0  # AP_Arming: failing pre-arm checks are re-announced every 30 s
STATE_STANDBY, STATE_ACTIVE, STATE_CRITICAL = 3, 4, 5
FLAG_CUSTOM, FLAG_AUTO, FLAG_GUIDED, FLAG_STABILIZE, FLAG_MANUAL, FLAG_ARMED = 1, 4, 8, 16, 64, 128
FORCE_DISARM_MAGIC = 21196

# name -> (default, is_integer); types, ranges and units: sitl/params.py
SCRIPT_REANNOUNCE_US = 3_000_000  # heliflight_act.lua: a GCS heartbeat after 3 s of silence
ARDUPILOT_PARAMS = {k: (v.default, v.is_int) for k, v in sitl_params.TABLES["ardupilot"].items()}
PX4_PARAMS = {k: (v.default, v.is_int) for k, v in sitl_params.TABLES["px4"].items()}
# a PX4 set up by `heliflight setup`: GCS loss lands, actuator outputs 1-4 are offboard-controlled
PX4_HELIFLIGHT_SETUP = {"NAV_DLL_ACT": 3.0, **{f"PWM_MAIN_FUNC{i}": 300.0 + i for i in range(1, 5)}}

# setpoint kinds
RATES, ATTITUDE, POSITION, VELOCITY, ACTUATORS = "rates", "attitude", "position", "velocity", "actuators"


@dataclass
class Setpoint:
    kind: str
    t_us: int
    pos_ned_m: tuple = (0.0, 0.0, 0.0)
    vel_ned_m_s: tuple = (0.0, 0.0, 0.0)
    acc_ned_m_s2: tuple = (0.0, 0.0, 0.0)
    yaw_rad: float | None = None
    yaw_rate_rad_s: float = 0.0
    rates_frd_rad_s: tuple = (0.0, 0.0, 0.0)
    euler_rad: tuple = (0.0, 0.0, 0.0)
    thrust01: float | None = None  # None: thrust ignored (hold vertical speed 0)
    u_rad: tuple = (0.0, 0.0, 0.0, 0.0)


@dataclass
class Hold:
    pos_ned_m: tuple
    yaw_rad: float


@dataclass
class Autopilot:
    flavour: str
    ctl: ApController
    amap: object  # heliflight.mixing.ActuatorMap
    dt_s: float
    home_alt_m: float = 0.0
    armed: bool = False
    mode: int = 0
    params: dict = field(default_factory=dict)
    events: list = field(default_factory=list)  # (severity, text)
    failsafe: str = ""
    landed: bool = True
    setpoint: Setpoint | None = None
    hold: Hold | None = None
    last_gcs_heartbeat_us: int | None = None
    t_us: int = 0
    _sp_times: deque = field(default_factory=lambda: deque(maxlen=8))
    _landed_since_us: int | None = None
    _est: object = None
    _last_sp: Setpoint | None = None
    _gcs_lost: bool = False
    # ArduPilot flavour: the firmware's RC inputs, rotor, EKF warm-up and the heliflight_act script
    factory_params: bool = False
    ekf_warmup_s: float = 2.0
    rate_loop: str = "firmware"  # ArduPilot GUIDED body rates: "firmware" response or our "fast" loop
    rc: RcInputs = field(default_factory=RcInputs)
    rotor: Rotor = field(default_factory=Rotor)
    ekf: EkfWarmup = field(default_factory=EkfWarmup)
    lua: LuaActuators | None = None
    _switch: str = ""
    _disarm_since_us: int | None = None
    _prearm_next_us: int = 0
    _stick_vel_ne: list = field(default_factory=lambda: [0.0, 0.0])
    _script_start_us: int | None = None
    _climb_m_s: float = 0.0
    _hfa_saved: dict = field(default_factory=dict)
    mission_store: object = None  # sitl.mission.MissionStore (set by the server)
    mission: object = None  # sitl.mission.MissionRunner
    circle: object = None  # sitl.mission.Circle while in CIRCLE

    def __post_init__(self):
        if self.flavour not in FLAVOURS:
            raise ValueError(f"flavour must be one of {list(FLAVOURS)}, got {self.flavour!r}")
        if self.rate_loop not in RATE_LOOPS:
            raise ValueError(f"rate_loop must be one of {list(RATE_LOOPS)}, got {self.rate_loop!r}")
        table = ({k: v for k, v in ARDUPILOT_PARAMS.items() if k not in HFA_PARAMS} if self.flavour == "ardupilot"
                 else PX4_PARAMS)
        self.param_types = {k: isint for k, (_, isint) in table.items()}
        self.params = {k: float(v) for k, (v, _) in table.items()} | self.params
        if not self.factory_params:
            self.params |= HELIFLIGHT_SETUP if self.ardupilot else PX4_HELIFLIGHT_SETUP
        self.mode = self.modes["STABILIZE" if self.ardupilot else "POSCTL"] if not self.mode else self.mode
        self.ekf = EkfWarmup(self.ekf_warmup_s, self.t_us)
        self._prearm_next_us = self.t_us + int(PREARM_DISPLAY_S * 1e6)

    # -- boot (ArduPilot flavour) ----------------------------------------------------------

    def boot(self, t_us: int, script_present: bool) -> None:
        """Power-on or MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: parameters kept, EKF warm-up again,
        the heliflight_act script starts only if SCR_ENABLE is 1 now and its file exists."""
        self.t_us = t_us
        self.armed, self.setpoint, self.failsafe, self._gcs_lost = False, None, "", False
        self.mode = self.modes["STABILIZE" if self.ardupilot else "POSCTL"]
        self.ctl.reset()
        self.ekf = EkfWarmup(self.ekf_warmup_s, t_us)
        self.rotor = Rotor()
        self.rc.release_all()
        self._switch = ""
        self._prearm_next_us = t_us + int(PREARM_DISPLAY_S * 1e6)
        self.lua = None
        for k in HFA_PARAMS:  # the script's parameters exist only while it runs (values kept, as in eeprom)
            if k in self.params:
                self._hfa_saved[k] = self.params.pop(k)
        run = self.ardupilot and int(self.params["SCR_ENABLE"]) == 1 and script_present
        self._script_start_us = t_us + int(SCRIPT_START_S * 1e6) if run else None

    def _start_script(self) -> None:
        """heliflight_act.lua starts: it creates HFA_TIMEOUT_MS and says so."""
        self._script_start_us = None
        for k in HFA_PARAMS:
            self.param_types.setdefault(k, ARDUPILOT_PARAMS[k][1])
            self.params.setdefault(k, self._hfa_saved.get(k, float(ARDUPILOT_PARAMS[k][0])))
        self.lua = LuaActuators(self.params["HFA_TIMEOUT_MS"])
        self._announce_script()

    def _announce_script(self) -> None:
        self.event(f"heliflight_act: ready, timeout {int(self.params['HFA_TIMEOUT_MS'])} ms")

    def skip_warmup(self) -> None:
        """start="air": EKF converged, rotor at speed (interlock as the RC says)."""
        self.ekf = EkfWarmup(0.0, self.t_us)
        self.rotor.set_running()
        if self._script_start_us is not None:
            self._start_script()

    # -- RC inputs and rotor (ArduPilot flavour) -------------------------------------------

    def rc_us(self, ch: int) -> int:
        return self.rc.value_us(ch, self.t_us, self.params["RC_OVERRIDE_TIME"])

    def rc_override(self, src_system: int, chans) -> bool:
        """RC_CHANNELS_OVERRIDE, honoured only from SYSID_MYGCS (GCS_Common.cpp)."""
        if not self.ardupilot or src_system != int(self.params["SYSID_MYGCS"]):
            return False
        self.rc.override(self.t_us, chans)
        return True

    @property
    def interlock(self) -> bool:
        """Motor interlock engaged: RC8 switch MIDDLE or HIGH (PX4: always, it has none)."""
        return not self.ardupilot or switch_position(self.rc_us(INTERLOCK_CH)) != "LOW"

    def lift_scale(self) -> float:
        """Rotor thrust relative to flight speed (thrust ~ rotor speed squared)."""
        return 1.0 if not self.ardupilot else self.rotor.speed ** 2

    def _update_rotor(self) -> None:
        if self._script_start_us is not None and self.t_us >= self._script_start_us:
            self._start_script()
        pos = switch_position(self.rc_us(INTERLOCK_CH))
        if pos != self._switch:
            if self._switch:
                self.event(f"RC{INTERLOCK_CH}: MotorInterlock {pos}")
            self._switch = pos
        self.rotor.update(self.dt_s, self.armed and pos != "LOW", self.params)
        if not self.armed:
            self._disarm_since_us = None
            if self.t_us >= self._prearm_next_us:
                self._prearm_next_us = self.t_us + int(PREARM_DISPLAY_S * 1e6)
                reason = self._arm_blocker()
                if reason:
                    self.event(f"PreArm: {reason}", SEV_CRITICAL)
            return
        # Copter::auto_disarm_check: rotor stopped (interlock off) for DISARM_DELAY -> disarm
        delay = self.params["DISARM_DELAY"]
        if self.rotor.speed > 0.0 or delay <= 0:
            self._disarm_since_us = None
        elif self._disarm_since_us is None:
            self._disarm_since_us = self.t_us
        elif self.t_us - self._disarm_since_us >= delay * 1e6:
            self.armed = False
            self._disarm_since_us = None
            self.event("Disarming motors")

    def _arm_blocker(self) -> str:
        """The first failing check, worded as the firmware (AP_Arming_Copter), or ''."""
        if self.interlock:
            return "Motor Interlock Enabled"
        if self._in(*GPS_MODES) and not self.ekf.position_ok(self.t_us):
            # measured: the AHRS check speaks first, until the GPS is detected
            return "Need Position Estimate" if self.ekf.gps_fix(self.t_us) else "AHRS: EK3 sources require GPS"
        return ""

    # -- names -----------------------------------------------------------------------------

    @property
    def ardupilot(self) -> bool:
        return self.flavour == "ardupilot"

    @property
    def modes(self) -> dict:
        return ARDUPILOT_MODES if self.ardupilot else PX4_MODES

    @property
    def mode_name(self) -> str:
        for k, v in self.modes.items():
            if v == self.mode:
                return k
        return f"MODE_{self.mode}"

    def _in(self, *names: str) -> bool:
        return self.mode_name in names

    @property
    def offboard(self) -> bool:
        return self._in("GUIDED") if self.ardupilot else self._in("OFFBOARD")

    def event(self, text: str, severity: int = SEV_INFO) -> None:
        self.events.append((severity, text[:50]))

    # -- heartbeat fields ------------------------------------------------------------------

    def base_mode(self) -> int:
        b = FLAG_CUSTOM | FLAG_STABILIZE
        if self.ardupilot:
            b |= FLAG_MANUAL
            if self._in("GUIDED", "RTL", "LAND", "AUTO", "CIRCLE"):
                b |= FLAG_GUIDED
        elif self.mode_name.startswith("AUTO"):
            b |= FLAG_AUTO | FLAG_GUIDED
        elif self._in("OFFBOARD", "POSCTL"):
            b |= FLAG_GUIDED
        else:
            b |= FLAG_MANUAL
        return b | (FLAG_ARMED if self.armed else 0)

    def system_status(self) -> int:
        if self.failsafe:
            return STATE_CRITICAL
        return STATE_ACTIVE if self.armed else STATE_STANDBY

    # -- parameters ------------------------------------------------------------------------

    def param_set(self, name: str, value: float) -> bool:
        """Store ``value`` if the table allows it; else keep the old value and say why."""
        spec = sitl_params.TABLES[self.flavour].get(name)
        why = "unknown parameter" if spec is None else spec.problem(value)
        if why is not None:
            self.event(f"Param denied {name}: {why}", SEV_WARNING)
            return False
        self.params[name] = float(value)
        return True

    # -- GCS link --------------------------------------------------------------------------

    def gcs_heartbeat(self, src_system: int) -> None:
        if src_system == int(self.params["SYSID_MYGCS"]):
            last = self.last_gcs_heartbeat_us
            if self.lua is not None and (last is None or self.t_us - last > SCRIPT_REANNOUNCE_US):
                self._announce_script()  # heliflight_act.lua repeats its ready line to a GCS that (re)appears
            self.last_gcs_heartbeat_us = self.t_us
            self._gcs_lost = False

    # -- modes and arming ------------------------------------------------------------------

    def _capture_hold(self) -> None:
        e = self._est
        if e is None:
            self.hold = Hold((0.0, 0.0, 0.0), 0.0)
        else:
            self.hold = Hold(tuple(e.pos_ned_m), e.euler_rad[2])

    def _enter(self, custom_mode: int) -> None:
        if custom_mode != self.mode:
            self.mode = custom_mode
            self.ctl.reset()
            self._capture_hold()
            self._stick_vel_ne = [0.0, 0.0]
            self._climb_m_s = 0.0
            self.circle = None
            if self.mission is not None:
                self.mission.generation = -1  # AUTO resumes the current item afresh
        if not self.offboard:
            self.setpoint = None
        elif not self.ardupilot and self.stream_ok():
            self.setpoint = self._last_sp  # PX4 flies the setpoint already streaming
        self.failsafe = ""

    def stream_ok(self) -> bool:
        """PX4: offboard control is available while the newest setpoint is younger than
        COM_OF_LOSS_T (commander's offboard check), so MAVSDK's documented start (one setpoint,
        then ``offboard.start()``, its 20 Hz resend following) is accepted."""
        ts = self._sp_times
        return bool(ts) and self.t_us - ts[-1] <= self.params["COM_OF_LOSS_T"] * 1e6

    def set_mode(self, custom_mode: int) -> int:
        if custom_mode not in self.modes.values():
            self.event(f"Unknown mode {custom_mode}", SEV_WARNING)
            return DENIED
        name = [k for k, v in self.modes.items() if v == custom_mode][0]
        if name == "OFFBOARD" and not self.stream_ok():
            self.event("Offboard refused: no offboard setpoint", SEV_WARNING)
            return DENIED
        if name == "AUTO.TAKEOFF":
            return self.takeoff(float("nan"))
        if self.ardupilot and self.armed and name in GPS_MODES and not self.ekf.position_ok(self.t_us):
            self.event(f"Mode change to {name} failed: requires position", SEV_WARNING)  # Copter::set_mode
            return FAILED
        self._enter(custom_mode)
        return ACCEPTED

    def set_mode_px4(self, main: int, sub: int) -> int:
        return self.set_mode(px4_mode(int(main), int(sub)))

    def arm(self, arm: bool, force: bool = False) -> int:
        if arm == self.armed:
            return ACCEPTED
        if arm:
            if self._in("LAND", "RTL", "AUTO.LAND", "AUTO.RTL", "AUTO", "CIRCLE"):  # ArduCopter: not armable
                self.event(f"Arm: mode {self.mode_name} not armable", SEV_WARNING)
                return DENIED
            if self._in("OFFBOARD") and not self.stream_ok():
                self.event("Arm refused: no offboard setpoint stream", SEV_WARNING)
                return DENIED
            reason = self._arm_blocker() if self.ardupilot else ""
            if reason:  # AP_Arming::check_failed while arming: "Arm: ", MAV_SEVERITY_CRITICAL
                self.event(f"Arm: {reason}", SEV_CRITICAL)
                return FAILED
            self.armed = True
            self.ctl.reset()
            self._capture_hold()
            if self.ardupilot and int(self.params["ARMING_CHECK"]) == 0:
                self.event("Warning: Arming Checks Disabled", SEV_WARNING)
            self.event("Arming motors")
            return ACCEPTED
        if not self.landed and not force:
            self.event("Disarm refused: flying", SEV_WARNING)
            return DENIED
        self.armed = False
        self.event("Disarming motors")
        return ACCEPTED

    def takeoff(self, alt_param: float) -> int:
        """MAV_CMD_NAV_TAKEOFF: ArduPilot in GUIDED, param7 m above home; PX4 param7 AMSL."""
        if self.ardupilot:  # Mode::do_user_takeoff: refusals are MAV_RESULT_FAILED
            if not self._in("GUIDED") or not self.armed:
                self.event("Takeoff: need GUIDED and armed", SEV_WARNING)
                return FAILED
            if not self.interlock:
                self.event("Takeoff: motor interlock disabled", SEV_WARNING)
                return FAILED
            alt = alt_param
        else:
            alt = self.params["MIS_TAKEOFF_ALT"] if not math.isfinite(alt_param) else alt_param - self.home_alt_m
        if not (math.isfinite(alt) and 0.5 <= alt <= 500.0):
            self.event("Takeoff: bad altitude", SEV_WARNING)
            return DENIED
        if not self.landed:
            self.event("Takeoff: already flying", SEV_WARNING)
            return FAILED
        if not self.ardupilot:
            self._enter(PX4_MODES["AUTO.TAKEOFF"])
        self._capture_hold()
        h = self.hold
        self.hold = Hold((h.pos_ned_m[0], h.pos_ned_m[1], -alt), h.yaw_rad)
        self.setpoint = None
        self.event(f"Takeoff to {alt:.1f} m")
        return ACCEPTED

    def reposition(self, pos_ned_m: tuple, yaw_rad: float | None, change_mode: bool) -> int:
        """MAV_CMD_DO_REPOSITION: ArduPilot flies there in GUIDED (switching to it only with
        MAV_DO_REPOSITION_FLAGS_CHANGE_MODE); PX4 holds there in AUTO.LOITER."""
        if not self.armed or self.landed:
            self.event("Reposition: not flying", SEV_WARNING)
            return DENIED
        yaw = yaw_rad if yaw_rad is not None else (self._est.euler_rad[2] if self._est is not None else 0.0)
        if not self.ardupilot:
            self._enter(PX4_MODES["AUTO.LOITER"])
            self.hold = Hold(tuple(pos_ned_m), yaw)
            return ACCEPTED
        if not self._in("GUIDED"):
            if not change_mode:
                return DENIED
            self._enter(ARDUPILOT_MODES["GUIDED"])
        self.setpoint = Setpoint(POSITION, self.t_us, pos_ned_m=tuple(pos_ned_m), yaw_rad=yaw)
        return ACCEPTED

    def land(self) -> int:
        return self.set_mode(self.modes["LAND" if self.ardupilot else "AUTO.LAND"])

    # -- setpoints -------------------------------------------------------------------------

    def _accept(self, sp: Setpoint) -> bool:
        self._sp_times.append(self.t_us)
        self._last_sp = sp
        if not self.offboard:
            return False
        self.setpoint = sp
        if self.failsafe == "offboard":
            self.failsafe = ""
            self.event("Offboard setpoints resumed")
        return True

    def attitude_target(self, type_mask: int, q_wxyz, rates_frd, thrust: float) -> bool:
        vals = list(rates_frd) + [thrust]
        att_ignored = bool(type_mask & 128)
        if not all(math.isfinite(v) for v in vals) or (not att_ignored and not all(math.isfinite(v) for v in q_wxyz)):
            self.event("Rejected non-finite attitude target", SEV_WARNING)
            return False
        rates = tuple(0.0 if type_mask & (1 << i) else float(rates_frd[i]) for i in range(3))
        thrust01 = None if type_mask & 64 else min(max(float(thrust), 0.0), 1.0)
        if att_ignored:
            return self._accept(Setpoint(RATES, self.t_us, rates_frd_rad_s=rates, thrust01=thrust01))
        try:
            eul = tuple(float(v) for v in euler_from_quaternion(q_wxyz))
        except ValueError:
            self.event("Rejected zero attitude quaternion", SEV_WARNING)
            return False
        return self._accept(Setpoint(ATTITUDE, self.t_us, euler_rad=eul, rates_frd_rad_s=rates, thrust01=thrust01))

    def position_target(self, frame: int, type_mask: int, pos, vel, acc, yaw: float, yaw_rate: float) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED; frames LOCAL_NED 1, LOCAL_OFFSET_NED 7, BODY_NED 8, BODY_OFFSET_NED 9."""
        if frame not in (1, 7, 8, 9):
            self.event(f"Position target: frame {frame} unsupported", SEV_WARNING)
            return False
        use_pos = not type_mask & 0b111
        use_vel = not type_mask & 0b111000
        use_acc = not type_mask & 0b111000000
        use_yaw = not type_mask & 1024
        use_yaw_rate = not type_mask & 2048
        vals = (list(pos) if use_pos else []) + (list(vel) if use_vel else []) + (list(acc) if use_acc else [])
        vals += ([yaw] if use_yaw else []) + ([yaw_rate] if use_yaw_rate else [])
        if not all(math.isfinite(float(v)) for v in vals):
            self.event("Rejected non-finite position target", SEV_WARNING)
            return False
        if not (use_pos or use_vel):
            self.event("Position target: need position or velocity", SEV_WARNING)
            return False
        e = self._est
        psi = e.euler_rad[2] if e is not None else 0.0
        pos, vel, acc = (tuple(float(v) for v in a) for a in (pos, vel, acc))
        if frame in (8, 9):  # body frames: offsets and velocities rotated by yaw
            c, s = math.cos(psi), math.sin(psi)
            rot = lambda a: (c * a[0] - s * a[1], s * a[0] + c * a[1], a[2])  # noqa: E731
            pos, vel, acc = rot(pos), rot(vel), rot(acc)
        if frame in (7, 8, 9) and e is not None:
            pos = tuple(e.pos_ned_m[i] + pos[i] for i in range(3))
        sp = Setpoint(
            POSITION if use_pos else VELOCITY, self.t_us, pos_ned_m=pos,
            vel_ned_m_s=vel if use_vel else (0.0, 0.0, 0.0), acc_ned_m_s2=acc if use_acc else (0.0, 0.0, 0.0),
            yaw_rad=float(yaw) if use_yaw else None, yaw_rate_rad_s=float(yaw_rate) if use_yaw_rate else 0.0,
        )
        if sp.yaw_rad is None and not use_yaw_rate:
            cur = self.setpoint
            sp.yaw_rad = cur.yaw_rad if cur is not None and cur.yaw_rad is not None else psi
        return self._accept(sp)

    def actuator_target(self, u_rad) -> bool:
        if not all(math.isfinite(float(v)) for v in u_rad):
            self.event("Rejected non-finite actuator target", SEV_WARNING)
            return False
        return self._accept(Setpoint(ACTUATORS, self.t_us, u_rad=tuple(float(v) for v in u_rad)))

    # -- failsafes -------------------------------------------------------------------------

    def _check_failsafes(self) -> None:
        sp = self.setpoint
        if self.offboard and sp is not None and not (self.ardupilot and sp.kind == POSITION):
            timeout = self.params["GUID_TIMEOUT" if self.ardupilot else "COM_OF_LOSS_T"]
            if self.t_us - sp.t_us > timeout * 1e6:
                self.setpoint = None
                self.ctl.reset()
                self._capture_hold()
                if self.ardupilot:
                    self.failsafe = "offboard"
                    self.event("Guided setpoint timeout: holding position", SEV_WARNING)
                else:
                    act = int(self.params["COM_OBL_RC_ACT"])
                    self._enter(PX4_MODES["AUTO.LAND" if act == 4 else "AUTO.LOITER"])
                    self.failsafe = "offboard"
                    self.event("Failsafe: offboard lost, " + ("landing" if act == 4 else "holding"), SEV_CRITICAL)
        if self.armed and self.last_gcs_heartbeat_us is not None and not self._gcs_lost:
            if self.ardupilot:
                act, timeout = int(self.params["FS_GCS_ENABLE"]), self.params["FS_GCS_TIMEOUT"]
                target = {1: "RTL", 2: "RTL", 3: "RTL", 4: "LAND", 5: "LAND"}.get(act)
            else:
                act, timeout = int(self.params["NAV_DLL_ACT"]), self.params["COM_DL_LOSS_T"]
                target = {1: "AUTO.LOITER", 2: "AUTO.RTL", 3: "AUTO.LAND"}.get(act)
            if target and self.t_us - self.last_gcs_heartbeat_us > timeout * 1e6:
                self._enter(self.modes[target])
                self._gcs_lost = True  # once per loss: the pilot may change mode afterwards
                self.failsafe = "gcs"
                self.event(f"Failsafe: GCS heartbeat lost, {target}", SEV_CRITICAL)

    # -- control step ----------------------------------------------------------------------

    def _update_landed(self, est) -> None:
        z, vz = est.pos_ned_m[2], est.vel_ned_m_s[2]
        near_ground = z > -0.15 and abs(vz) < 0.3
        if near_ground:
            if self._landed_since_us is None:
                self._landed_since_us = self.t_us
        else:
            self._landed_since_us = None
            self.landed = False
        if near_ground and (not self.armed or self.t_us - self._landed_since_us > 500_000):
            self.landed = True

    def step(self, t_us: int, est) -> list[float]:
        """Run one autopilot cycle on the estimate ``est``; returns u_rad (before mixing)."""
        self.t_us = t_us
        self._est = est
        if self.hold is None:
            self._capture_hold()
        self._update_landed(est)
        if self.ardupilot:
            self._update_rotor()
        self._check_failsafes()
        u_off = [float(self.amap.dcol_from_thrust01(0.0)), 0.0, 0.0, 0.0]
        if not self.armed:
            return u_off
        if not (self.offboard and self.setpoint is not None and self.setpoint.kind == RATES):
            self.ctl.rate_ref.active = False  # the firmware-like rate reference restarts from the vehicle's rates
        if self.ardupilot and self.landed and not self.rotor.runup_complete:
            self.ctl.reset()  # on the ground until the rotor is at speed (take-off waits for run-up)
            return u_off
        if self.offboard and self.setpoint is not None:
            return self._fly_setpoint(est, self.setpoint)
        return self._fly_mode(est)

    def _ground_idle(self, est) -> list[float]:
        self.ctl.reset()
        return [self.ctl.dcol_for_accel_z(est, 0.3 * self.ctl.gravity), 0.0, 0.0, 0.0]

    def _fly_mode(self, est) -> list[float]:
        h = self.hold
        name = self.mode_name
        if name in ("LAND", "AUTO.LAND"):
            if self.landed and self._landed_since_us is not None and self.t_us - self._landed_since_us > 1_000_000:
                self.armed = False
                self.event("Landed: disarming")
                return [float(self.amap.dcol_from_thrust01(0.0)), 0.0, 0.0, 0.0]
            speed = self.params["LAND_SPEED"] / 100.0 if self.ardupilot else self.params["MPC_LAND_SPEED"]
            return self._land_cmd(est, h, speed)
        if name in ("RTL", "AUTO.RTL"):
            if math.hypot(est.pos_ned_m[0], est.pos_ned_m[1]) < 1.0:
                self._enter(self.modes["LAND" if self.ardupilot else "AUTO.LAND"])
                return self._fly_mode(est)
            return self.ctl.position(est, (0.0, 0.0, min(h.pos_ned_m[2], -3.0)), yaw_rad=h.yaw_rad)
        if name in ("AUTO", "AUTO.MISSION") and self.mission is not None:
            return sitl_mission.fly_auto(self, est)
        if self.landed and h.pos_ned_m[2] > -0.3:
            return self._ground_idle(est)
        if name == "CIRCLE":
            return sitl_mission.fly_circle(self, est)
        if name == "AUTO.TAKEOFF" and abs(est.pos_ned_m[2] - h.pos_ned_m[2]) < 0.2:
            self.event("Takeoff complete")
            self._enter(PX4_MODES["AUTO.LOITER"])
            self.hold = h
        if self.ardupilot and name in ("LOITER", "ALT_HOLD"):
            return self._fly_sticks(est, name)
        if name in ("STABILIZE", "MANUAL", "STABILIZED", "ALT_HOLD", "ALTCTL"):
            rates = self.ctl.attitude_rates(est, 0.0, 0.0, h.yaw_rad)
            return self.ctl.rates(est, rates, self.ctl.velocity_z(est, 0.0))
        if name == "ACRO":
            return self.ctl.rates(est, (0.0, 0.0, 0.0), self.ctl.velocity_z(est, 0.0))
        return self.ctl.position(est, h.pos_ned_m, yaw_rad=h.yaw_rad)

    def _pilot(self) -> tuple[float, float, float, float]:
        """Sticks roll, pitch, yaw in -1..1 (dead zones RCn_DZ) and the collective's climb rate m/s."""
        p = self.params
        return (stick_from_pwm(self.rc_us(1), int(p["RC1_DZ"])), stick_from_pwm(self.rc_us(2), int(p["RC2_DZ"])),
                stick_from_pwm(self.rc_us(4), int(p["RC4_DZ"])), climb_rate_from_throttle_m_s(self.rc_us(3), p))

    def _fly_sticks(self, est, name: str) -> list[float]:
        """ArduCopter LOITER / ALT_HOLD flown by the RC sticks (RC_CHANNELS_OVERRIDE or SITL defaults).

        Collective: climb rate (Copter::get_pilot_desired_climb_rate) slewed at PILOT_ACCEL_Z; yaw stick: PILOT_Y_RATE deg/s;
        ALT_HOLD roll/pitch: lean angle stick * ANGLE_MAX; LOITER roll/pitch: the lean angle's
        acceleration g tan(angle) integrated to a velocity target up to LOIT_SPEED, braking at
        LOIT_BRK_ACCEL 2.5 m/s^2 when centred (AC_Loiter).
        """
        roll, pitch, yaw, stick_climb = self._pilot()
        p, h, dt, g = self.params, self.hold, self.dt_s, self.ctl.gravity
        dv = p["PILOT_ACCEL_Z"] / 100.0 * dt  # the climb demand is slewed at PILOT_ACCEL_Z
        climb = self._climb_m_s + min(max(stick_climb - self._climb_m_s, -dv), dv)
        self._climb_m_s = climb
        up = p["PILOT_SPEED_UP"] / 100.0
        lim = (up, (p["PILOT_SPEED_DN"] / 100.0) or up)
        yaw_rate = math.radians(p["PILOT_Y_RATE"]) * yaw
        pos = list(h.pos_ned_m)
        yaw_t = math.remainder(h.yaw_rad + yaw_rate * dt, 2.0 * math.pi) if yaw else h.yaw_rad
        if climb:
            pos[2] = est.pos_ned_m[2]
        ang_max = math.radians(p["ANGLE_MAX"] / 100.0)
        if name == "ALT_HOLD":
            self.hold = Hold(tuple(pos), yaw_t)
            rates = self.ctl.attitude_rates(est, roll * ang_max, pitch * ang_max, yaw_t, yaw_rate)
            return self.ctl.rates(est, rates, self.ctl.velocity_z(est, -climb, limits_m_s=lim))
        v = self._stick_vel_ne
        psi = est.euler_rad[2]
        if roll or pitch:
            a_fwd, a_right = -g * math.tan(pitch * ang_max), g * math.tan(roll * ang_max)
            v[0] += (math.cos(psi) * a_fwd - math.sin(psi) * a_right) * dt
            v[1] += (math.sin(psi) * a_fwd + math.cos(psi) * a_right) * dt
            vmax = p["LOIT_SPEED"] / 100.0
            n = math.hypot(v[0], v[1])
            if n > vmax:
                v[0], v[1] = v[0] * vmax / n, v[1] * vmax / n
        else:
            n = math.hypot(v[0], v[1])
            k = max(n - 2.5 * dt, 0.0) / n if n > 0 else 0.0
            v[0], v[1] = v[0] * k, v[1] * k
        if v[0] or v[1]:
            pos[0], pos[1] = est.pos_ned_m[0], est.pos_ned_m[1]
        self.hold = Hold(tuple(pos), yaw_t)
        if not (v[0] or v[1] or climb or yaw):
            return self.ctl.position(est, self.hold.pos_ned_m, yaw_rad=yaw_t)
        kp = self.ctl.g.pos_xy_p_1_s
        vcmd = [v[i] if (v[0] or v[1]) else kp * (pos[i] - est.pos_ned_m[i]) for i in range(2)]
        vcmd.append(-climb if climb else self.ctl.g.pos_z_p_1_s * (pos[2] - est.pos_ned_m[2]))
        return self.ctl.position(est, est.pos_ned_m, vel_ff=tuple(vcmd), yaw_rad=yaw_t, yaw_rate_ff=yaw_rate,
                                 vel_only=True, vz_limits_m_s=lim)

    def _land_cmd(self, est, h: Hold, speed: float) -> list[float]:
        if self.landed:
            return self._ground_idle(est)
        u = self.ctl.position(est, (h.pos_ned_m[0], h.pos_ned_m[1], est.pos_ned_m[2]), yaw_rad=h.yaw_rad)
        u[0] = self.ctl.velocity_z(est, speed)
        return u

    def _dcol_for(self, est, thrust01: float | None) -> float:
        if thrust01 is None:
            return self.ctl.velocity_z(est, 0.0)
        if self.ardupilot and not int(self.params["GUID_OPTIONS"]) & 8:
            # ArduCopter guided: thrust is a climb-rate demand, 0.5 = hold
            up = self.params["WPNAV_SPEED_UP"] / 100.0
            dn = self.params["WPNAV_SPEED_DN"] / 100.0
            climb = (thrust01 - 0.5) * 2.0 * (up if thrust01 >= 0.5 else dn)
            return self.ctl.velocity_z(est, -climb)
        return float(self.amap.dcol_from_thrust01(thrust01))

    def _fly_setpoint(self, est, sp: Setpoint) -> list[float]:
        if sp.kind == ACTUATORS:
            self.ctl.reset()
            return list(sp.u_rad)
        if sp.kind == RATES:
            if self.ardupilot and self.rate_loop == "firmware":
                return self.ctl.firmware_rates(est, sp.rates_frd_rad_s, self._dcol_for(est, sp.thrust01))
            return self.ctl.rates(est, sp.rates_frd_rad_s, self._dcol_for(est, sp.thrust01))
        if sp.kind == ATTITUDE:
            r = self.ctl.attitude_rates(est, *sp.euler_rad)
            rates = [r[i] + sp.rates_frd_rad_s[i] for i in range(3)]
            return self.ctl.rates(est, rates, self._dcol_for(est, sp.thrust01))
        if sp.yaw_rad is None:  # yaw-rate control: integrate the yaw target
            sp.yaw_rad = est.euler_rad[2]
        yaw_t = sp.yaw_rad
        if sp.yaw_rate_rad_s:
            sp.yaw_rad = math.remainder(yaw_t + sp.yaw_rate_rad_s * self.dt_s, 2.0 * math.pi)
        if sp.kind == VELOCITY:
            return self.ctl.position(est, est.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, yaw_t,
                                     sp.yaw_rate_rad_s, vel_only=True)
        return self.ctl.position(est, sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, yaw_t, sp.yaw_rate_rad_s)
