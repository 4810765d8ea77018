"""ArduPilot TradHeli (ArduCopter-heli 4.5) specifics of start-up and hand-back.

Measured on the real firmware (ArduCopter-heli 4.5.7 SITL) and read in its source:
- Nothing streams until asked; the EKF has no position for ~38 s after boot (EKF_STATUS_REPORT
  flags 167: constant-position mode, then 831 when usable).
- The motor interlock is the RC channel with RCn_OPTION = 32 (RC8 by default): engaged when the
  switch reads MIDDLE or HIGH (> 1200 us, RC_Channel::read_3pos_switch). Arming is refused while it
  is engaged ("PreArm: Motor Interlock Enabled"); NAV_TAKEOFF is refused while it is disengaged
  (Mode::do_user_takeoff); after engaging it the rotor runs up over H_RSC_RUNUP_TIME (~13 s to full
  RPM with the default 10 s) and the take-off climbs only once the run-up is complete.
- RC channels 1-4 are stick inputs: ignored in GUIDED; in LOITER the collective stick is a climb
  rate (1000 us = full descent). With no radio the firmware's SITL reads the collective at 1000 us.
- NAV_TAKEOFF param7 is the height above home in m.
"""
from __future__ import annotations

from heliflight.bridge.session import BridgeError, Session
from heliflight.bridge.vehicle import GPS_FIX_3D, VehicleStatus, ekf_problems
from heliflight.bridge.virtual_rc import VirtualRC

NAME = "ArduPilot"
TAKEOVER_MODE = "GUIDED"
MOTOR_INTERLOCK_OPTION = 32  # RC_Channel::AUX_FUNC::MOTOR_INTERLOCK
SWITCH_LOW_BELOW_US, SWITCH_HIGH_ABOVE_US = 1200, 1800  # RC_Channel::AUX_SWITCH_PWM_TRIGGER_LOW / _HIGH
SWITCH_DEBOUNCE_S = 0.5  # aux switches act after 200 ms stable (RC_Channel::debounce_completed); margin
STICK_CENTRED_TOL_US = 60  # |collective - mid| within this: LOITER holds height (pilot deadzone order)
STATUS_STREAMS_HZ = {"EKF_STATUS_REPORT": 2.0, "GPS_RAW_INT": 1.0, "HOME_POSITION": 1.0, "RC_CHANNELS": 4.0,
                     "EXTENDED_SYS_STATE": 4.0, "SYS_STATUS": 1.0, "RPM": 4.0}
EKF_REPORT_GRACE_S = 3.0  # an ArduPilot that sends no EKF_STATUS_REPORT by then: judge by the telemetry alone
STICKS = ("RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW")


SIMULATOR_PARAM = "SIM_SPEEDUP"  # exists only in a SITL build (libraries/SITL/SITL.cpp): a real aircraft has none


def startup_params(output: str, virtual_rc: bool = False) -> list[str]:
    return (["H_RSC_RUNUP_TIME", *STICKS] + [f"RC{i}_OPTION" for i in range(1, 17)]
            + ([SIMULATOR_PARAM] if virtual_rc else []))


def simulator_evidence(params: dict[str, float | None]) -> str | None:
    """What says the autopilot is a simulator (None: a real aircraft, as far as it tells)."""
    v = params.get(SIMULATOR_PARAM)
    return None if v is None else f"it has {SIMULATOR_PARAM} ({v:g}), a SITL-only parameter"


def interlock_channel(params: dict[str, float | None]) -> int | None:
    for i in range(1, 17):
        v = params.get(f"RC{i}_OPTION")
        if v is not None and int(v) == MOTOR_INTERLOCK_OPTION:
            return i
    return None


def estimate_problems(s: Session, since_request_s: float) -> list[str]:
    """What is still missing for a usable position estimate: EKF flags, GPS fix, home, telemetry."""
    v = s.vehicle
    out = []
    if v.ekf_flags is not None:
        out += [f"EKF {p}" for p in ekf_problems(v.ekf_flags)]
    elif since_request_s < EKF_REPORT_GRACE_S:
        out.append("no EKF_STATUS_REPORT yet")
    if v.gps is not None and v.gps.fix_type < GPS_FIX_3D:
        out.append(f"GPS fix type {v.gps.fix_type} ({v.gps.satellites} satellites), need 3D")
    if v.home is None and v.ekf_flags is not None:
        out.append("home not set")
    if not s.estimator.ready:
        out.append("no ATTITUDE and LOCAL_POSITION_NED yet")
    return out


def takeoff_param_m(s: Session, height_m: float) -> float:
    return height_m


def flight_estimate_problem(s: Session) -> str | None:
    """In flight: what the EKF flags and the GPS fix say is wrong with the position estimate."""
    v = s.vehicle
    out = [f"EKF {p}" for p in ekf_problems(v.ekf_flags)] if v.ekf_flags is not None else []
    if v.gps is not None and v.gps.fix_type < GPS_FIX_3D:
        out.append(f"GPS fix type {v.gps.fix_type} ({v.gps.satellites} satellites)")
    return "; ".join(out) or None


class Pilot:
    """Motor interlock and sticks on ArduPilot: the real pilot (told what to do) or the virtual RC."""

    def __init__(self, s: Session, params: dict[str, float | None], virtual_rc: bool, pilot_timeout_s: float,
                 step_timeout_s: float):
        self.s, self.params = s, params
        self.pilot_timeout_s, self.step_timeout_s = pilot_timeout_s, step_timeout_s
        self.channel = interlock_channel(params)
        if self.channel is None:
            raise BridgeError("no RC channel is the motor interlock (RCn_OPTION = 32): a TradHeli needs one to arm; "
                              "set RC8_OPTION 32 (run heliflight setup)")
        self.reversed = bool(s.read_params([f"RC{self.channel}_REVERSED"], step_timeout_s).get(f"RC{self.channel}_REVERSED"))
        self.stick_channels = {n: int(params.get(n) or d) for n, d in zip(STICKS, (1, 2, 3, 4))}
        self.virtual = virtual_rc
        if virtual_rc:
            s.virtual_rc = VirtualRC(self._centred_sticks(), self.channel, self.reversed)

    def _centred_sticks(self) -> dict[int, int]:
        names = [f"RC{ch}_{k}" for ch in self.stick_channels.values() for k in ("MIN", "MAX", "TRIM")]
        p = self.s.read_params(names, self.step_timeout_s)
        out = {}
        for role, ch in self.stick_channels.items():
            lo, hi, trim = (p.get(f"RC{ch}_{k}") for k in ("MIN", "MAX", "TRIM"))
            lo, hi, trim = lo or 1000.0, hi or 2000.0, trim or 1500.0
            out[ch] = int(round((lo + hi) / 2 if role == "RCMAP_THROTTLE" else trim))
        return out

    def collective_mid_us(self) -> float:
        ch = self.stick_channels["RCMAP_THROTTLE"]
        p = self.s.read_params([f"RC{ch}_MIN", f"RC{ch}_MAX"], self.step_timeout_s)
        return ((p.get(f"RC{ch}_MIN") or 1000.0) + (p.get(f"RC{ch}_MAX") or 2000.0)) / 2

    def interlock_engaged(self) -> bool | None:
        pwm = self.s.vehicle.rc_pwm(self.channel)
        if pwm is None:
            return None
        return pwm <= SWITCH_HIGH_ABOVE_US if self.reversed else pwm >= SWITCH_LOW_BELOW_US  # MIDDLE or HIGH

    def _interlock_text(self) -> str:
        pwm = self.s.vehicle.rc_pwm(self.channel)
        return f"RC{self.channel} reads {pwm} us" if pwm is not None else "no RC_CHANNELS yet"

    def set_interlock(self, on: bool) -> None:
        """Engage or disengage the interlock: the virtual RC does it; a pilot is asked and awaited."""
        s = self.s
        word = "ON (engaged: rotor runs)" if on else "OFF (disengaged: rotor stopped)"
        if self.virtual:
            s.virtual_rc.set_interlock(on)
            s.log(f"virtual RC: motor interlock RC{self.channel} {word}")
            timeout = self.step_timeout_s
        else:
            if self.interlock_engaged() is on:
                return
            s.log(f"PILOT: switch the motor interlock (RC{self.channel}) {word}; {self._interlock_text()}; "
                  f"waiting up to {self.pilot_timeout_s:.0f} s")
            timeout = self.pilot_timeout_s
        s.wait(f"the motor interlock RC{self.channel} {word}", lambda: self.interlock_engaged() is on, timeout,
               self._interlock_text)
        stable_until = s.clock() + SWITCH_DEBOUNCE_S
        s.wait("the switch debounce", lambda: s.clock() >= stable_until, SWITCH_DEBOUNCE_S + 1.0)
        if self.interlock_engaged() is not on:
            raise BridgeError(f"the motor interlock RC{self.channel} did not stay {word}: {self._interlock_text()}")
        s.event("info", f"motor interlock {'on' if on else 'off'}", channel=self.channel)

    def wait_sticks_taken(self) -> None:
        """The autopilot reads our virtual sticks (it ignores overrides from anyone but SYSID_MYGCS)."""
        rc = self.s.virtual_rc
        want = rc.channels_us()

        def taken() -> bool:
            return all(self.s.vehicle.rc_pwm(ch) == v for ch, v in want.items())

        self.s.wait("the autopilot to read the virtual RC (RC_CHANNELS = our override)", taken, self.step_timeout_s,
                    lambda: f"RC_CHANNELS {[self.s.vehicle.rc_pwm(ch) for ch in want]} us, sent {list(want.values())} us")
        self.s.log("virtual RC active: sticks " + ", ".join(f"RC{ch} {v}" for ch, v in rc.sticks_us.items())
                   + f" us, interlock RC{rc.interlock_channel} {rc.interlock_us()} us")

    def wait_runup(self) -> None:
        """Rotor run-up after engaging the interlock: H_RSC_RUNUP_TIME and, with an RPM sensor, a steady RPM."""
        s = self.s
        runup_s = float(self.params.get("H_RSC_RUNUP_TIME") or 10.0)
        start = s.clock()
        s.log(f"rotor run-up: H_RSC_RUNUP_TIME = {runup_s:g} s")

        def done() -> bool:
            now = s.clock()
            steady = s.vehicle.rotor_speed_steady(now)
            return now - start >= runup_s and steady is not False

        def progress() -> str:
            rpm = s.vehicle.rpm[-1][1] if s.vehicle.rpm else None
            return f"{s.clock() - start:.0f} s of {runup_s:g} s" + (f", rotor {rpm:.0f} rpm" if rpm is not None else "")

        s.wait("the rotor run-up", done, runup_s + 30.0, progress)
        rpm = s.vehicle.rpm[-1][1] if s.vehicle.rpm else None
        s.log(f"rotor run-up complete after {s.clock() - start:.1f} s" + (f" ({rpm:.0f} rpm)" if rpm else ""))
        s.event("info", "rotor run-up complete", runup_s=round(s.clock() - start, 2))


def pilot_for(s: Session, cfg, params: dict[str, float | None]) -> "Pilot | None":
    """The interlock and sticks' owner when the bridge arms or plays the RC; None if the pilot armed."""
    if not ((cfg.arm and not s.ap_armed) or cfg.virtual_rc):
        return None
    pilot = Pilot(s, params, cfg.virtual_rc, cfg.pilot_timeout_s, cfg.step_timeout_s)
    if cfg.virtual_rc:
        pilot.wait_sticks_taken()
    s.wait("RC_CHANNELS", lambda: s.vehicle.rc is not None, cfg.step_timeout_s)
    return pilot


def choose_fallback(s: Session, cfg, params: dict[str, float | None], pilot: "Pilot | None") -> tuple[str, str]:
    if pilot is None:
        mid_us, ch = 1500.0, int(params.get("RCMAP_THROTTLE") or 3)
    else:
        mid_us, ch = pilot.collective_mid_us(), pilot.stick_channels["RCMAP_THROTTLE"]
    return fallback_for_rc(s.vehicle, cfg.fallback_mode, cfg.virtual_rc, mid_us, ch)


def before_arm(s: Session, cfg, pilot: "Pilot | None") -> None:
    """GUIDED first when the bridge takes off (ArduPilot's NAV_TAKEOFF is GUIDED's); interlock off to arm."""
    if cfg.takeoff_alt_m is not None:
        s.switch_mode(TAKEOVER_MODE, cfg.mode_timeout_s)
    if pilot is not None:
        pilot.set_interlock(False)


def run_up(pilot: "Pilot | None") -> None:
    """After the bridge armed: interlock on, rotor run-up (a pilot who armed has run it up)."""
    if pilot is not None:
        pilot.set_interlock(True)
        pilot.wait_runup()


def before_takeoff(s: Session, cfg) -> None:
    s.switch_mode(TAKEOVER_MODE, cfg.mode_timeout_s)


def prestream_s(cfg) -> float:
    """GUIDED takes a mode request at once: no pre-stream."""
    return 0.0


def check_output_path(bridge) -> None:
    """Servo-level output: the Lua path is live and hands the servos back (``Bridge.verify_actuator_path``)."""
    bridge.verify_actuator_path()


def fallback_for_rc(v: VehicleStatus, requested: str, virtual_rc: bool, collective_mid_us: float,
                    collective_channel: int) -> tuple[str, str]:
    """(mode, why) for the hand-back. LOITER only with a live pilot on centred sticks; LAND otherwise.

    A pilot's RC is live when RC_CHANNELS arrive, SYS_STATUS does not report the receiver unhealthy and
    the signal is not 0; LOITER reads the collective as a climb rate, so it must sit mid-stick.
    """
    pwm = v.rc_pwm(collective_channel)
    live = (not virtual_rc and v.rc is not None and v.rc.rssi != 0 and v.rc_receiver_healthy() is not False
            and pwm is not None)
    centred = pwm is not None and abs(pwm - collective_mid_us) <= STICK_CENTRED_TOL_US
    if virtual_rc:
        pilot = "the virtual RC stops with the bridge, so no sticks would hold LOITER"
    elif not live:
        pilot = "no live pilot RC"
    elif not centred:
        pilot = (f"the collective stick (RC{collective_channel}) reads {pwm} us, not centred "
                 f"({collective_mid_us:.0f} us): LOITER would {'descend' if pwm < collective_mid_us else 'climb'}")
    else:
        pilot = ""
    if requested == "auto":
        if pilot:
            return "LAND", f"LAND: {pilot}"
        return "LOITER", f"LOITER: pilot RC live, collective centred ({pwm} us)"
    if requested == "LOITER" and pilot:
        raise BridgeError(f"--fallback LOITER refused: {pilot}; use --fallback LAND (or auto), or fly with a "
                          f"pilot on a live transmitter")
    if requested == "HOLD":
        raise BridgeError("--fallback HOLD is PX4's; on ArduPilot use LOITER (pilot on sticks) or LAND")
    return requested, f"{requested}: as requested"
