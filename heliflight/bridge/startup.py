"""Start-up, from the first HEARTBEAT to the moment the bridge may take over.

Every check that can run before arming runs before arming; each step logs what it does, has its own
timeout and fails with a reason (the autopilot's own words when it gave some):
  1. the autopilot's HEARTBEAT: flavour, ids; from here our heartbeat flows (``Session.pump``);
  2. its parameters: what ``heliflight setup`` sets for this output (``setup.setup_problems``) and the
     autopilot module's own checks; refused with "run heliflight setup ..." if one is off;
  3. telemetry and status streams (SET_MESSAGE_INTERVAL), then a usable estimate: EKF flags, GPS fix,
     home (its own timeout, progress every 5 s), then the achieved telemetry rates;
  4. before arming: the mission fits the envelope from the take-off point, this computer runs the law's
     update in half a loop period (``check_compute``), the fallback mode fits the RC situation (no
     live pilot: LAND, said now), the virtual RC is read back by the autopilot;
  5. arming (motor interlock off first), rotor run-up (interlock on), take-off: done when within
     0.3 m of the height and |climb| < 0.3 m/s for 1 s.
Autopilot-specific steps are in ``ardupilot`` and ``px4``, one module each with the same functions
(``Autopilot`` below); this module and ``flight`` name no autopilot. Servo-level output is verified
live just before take-over (``flight``, ``actuator_check``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from heliflight.bridge import ardupilot, px4, setup
from heliflight.bridge.link import mavlink
from heliflight.bridge.missions import MissionError, check_envelope, make_mission
from heliflight.bridge.session import BridgeError, Session
from heliflight.trajectory import Hover, starting_at

TAKEOFF_TOL_M, TAKEOFF_CLIMB_TOL_M_S, TAKEOFF_SETTLE_S = 0.3, 0.3, 1.0
# horizontal speed of a settled hover: ArduCopter-heli's own take-off leaves a 0.2-0.27 m/s sway for
# ~5 s after reaching height (calm and in wind); its hover in SIM_WIND turbulence stays below 0.072 m/s
TAKEOFF_SPEED_TOL_M_S = 0.1


class Autopilot(Protocol):
    """What ``heliflight.bridge.ardupilot`` and ``.px4`` provide (modules: one place per autopilot)."""

    NAME: str
    TAKEOVER_MODE: str
    STATUS_STREAMS_HZ: dict[str, float]

    def startup_params(self, output: str, virtual_rc: bool = False) -> list[str]: ...
    def simulator_evidence(self, params: dict[str, float | None]) -> str | None: ...
    def estimate_problems(self, s: Session, since_request_s: float) -> list[str]: ...
    def pilot_for(self, s: Session, cfg, params: dict[str, float | None]): ...
    def choose_fallback(self, s: Session, cfg, params: dict[str, float | None], pilot) -> tuple[str, str]: ...
    def before_arm(self, s: Session, cfg, pilot) -> None: ...
    def run_up(self, pilot) -> None: ...
    def before_takeoff(self, s: Session, cfg) -> None: ...
    def takeoff_param_m(self, s: Session, height_m: float) -> float: ...
    def flight_estimate_problem(self, s: Session) -> str | None: ...
    def prestream_s(self, cfg) -> float: ...
    def check_output_path(self, bridge) -> None: ...


AUTOPILOTS: dict[str, Autopilot] = {"ardupilot": ardupilot, "px4": px4}


@dataclass
class StartupState:
    """What start-up found and did; filled in as it goes, so an abort knows what to undo."""

    autopilot: Autopilot | None = None  # heliflight.bridge.ardupilot or .px4
    fallback_mode: str | None = None
    we_armed: bool = False  # the bridge armed the vehicle (an abort disarms it on the ground)


def autopilot_module(flavour: str) -> Autopilot:
    return AUTOPILOTS[flavour]


def connect(s: Session, cfg) -> Autopilot:
    s.log(f"connecting to {cfg.connect}; waiting up to {cfg.connect_timeout_s:.0f} s for an autopilot HEARTBEAT")
    s.link.send_heartbeat()
    s.wait("the autopilot HEARTBEAT (is the autopilot on this link? right port/baud?)",
           lambda: s.flavour != "unknown", cfg.connect_timeout_s)
    ap = autopilot_module(s.flavour)
    s.log(f"autopilot: {ap.NAME} sysid {s.link.target_system} compid {s.link.target_component}, mode {s.ap_mode}, "
          f"{'armed' if s.ap_armed else 'disarmed'}")
    s.event("info", f"autopilot {s.flavour}", sysid=s.link.target_system, compid=s.link.target_component)
    return ap


def wait_estimate(s: Session, cfg, ap: Autopilot, rate_hz: float) -> None:
    why = baud_problem(serial_baud(cfg), rate_hz)
    if why:
        raise BridgeError(f"telemetry at {rate_hz:g} Hz refused before arming: {why}")
    streams = {"ATTITUDE": rate_hz, "LOCAL_POSITION_NED": rate_hz}
    s.request_streams(streams, cfg.step_timeout_s)
    s.keep_streams(streams)
    s.request_streams(ap.STATUS_STREAMS_HZ, cfg.step_timeout_s, optional=True)
    t_req = s.clock()

    def problems() -> list[str]:
        return ap.estimate_problems(s, s.clock() - t_req)

    if problems():
        s.log(f"waiting for a usable position estimate (up to {cfg.estimate_timeout_s:.0f} s): {'; '.join(problems())}")
    s.wait("a usable position estimate", lambda: not problems(), cfg.estimate_timeout_s, lambda: "; ".join(problems()))
    est = s.estimator.estimate()
    s.log(f"position estimate usable: NED {[round(float(v), 2) for v in est.pos_ned_m]} m"
          + (f", EKF flags {s.vehicle.ekf_flags}" if s.vehicle.ekf_flags is not None else "")
          + (f", GPS fix {s.vehicle.gps.fix_type} ({s.vehicle.gps.satellites} sats)" if s.vehicle.gps else ""))


# MAVLink 2 frames of the two loop streams (12 bytes of header and CRC + payload): ATTITUDE 28, LOCAL_POSITION_NED 28
LOOP_STREAM_BYTES = 40 + 40
UART_BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
BAUD_MARGIN = 2.0  # the status streams, our setpoints' echo, parameters and statustext share the link


def serial_baud(cfg) -> int | None:
    from heliflight.bridge.link import serial_device

    dev = serial_device(cfg.connect)
    return None if dev is None else (dev[1] or cfg.baud)


def baud_problem(baud: int | None, rate_hz: float) -> str | None:
    """Why a serial link at ``baud`` cannot carry the loop's telemetry at ``rate_hz`` (None: it can)."""
    if baud is None:
        return None
    need_baud = LOOP_STREAM_BYTES * rate_hz * UART_BITS_PER_BYTE * BAUD_MARGIN
    if baud >= need_baud:
        return None
    return (f"the serial link at {baud} baud carries {baud // UART_BITS_PER_BYTE} bytes/s; ATTITUDE and "
            f"LOCAL_POSITION_NED at {rate_hz:g} Hz need {LOOP_STREAM_BYTES * rate_hz:.0f} bytes/s, twice that with "
            f"the rest of the link: >= {need_baud:.0f} baud. Set the autopilot's SERIALn_BAUD for this port (921 = "
            f"921600) and --connect DEVICE,921600, or lower --rate")


RATE_CHECK_WINDOWS = 2  # a window short of the rate is measured again: one host stall is not a slow link


def _measure_rates(s: Session, window_s: float) -> dict[str, float]:
    """Messages per second of the two loop streams over ``window_s``, on the autopilot's own
    timestamps (time_boot_ms): what the autopilot sent and the link carried."""
    for n in ("Attitude", "LocalPosition"):
        s.counts[n] = []
    t_end = s.clock() + window_s
    s.wait("telemetry for the rate check", lambda: s.clock() >= t_end, window_s + 1.0)
    out = {}
    for n in ("Attitude", "LocalPosition"):
        ts = s.counts.pop(n)
        out[n] = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0
    return out


COMPUTE_SHARE_MAX = 0.5  # of the loop period: the rest of a cycle (read, safety, send) needs the remainder
COMPUTE_DRY_RUNS = 100


def check_compute(s: Session, cfg, law) -> float:
    """The law's update timed ``COMPUTE_DRY_RUNS`` times on the current estimate and a hover reference
    (the law is reset afterwards and again at the take-over); BridgeError when the median takes more
    than ``COMPUTE_SHARE_MAX`` of the period: this computer cannot hold ``--rate``. Returns the median (s)."""
    est = s.estimator.estimate()
    ref = starting_at(Hover(), est.pos_ned_m, float(est.euler_rad[2]))(0.0)
    period_s = 1.0 / cfg.rate_hz
    times = []
    for _ in range(COMPUTE_DRY_RUNS):
        t0 = s.clock()
        law.update(est, ref, period_s)
        times.append(s.clock() - t0)
    law.reset()
    med = float(np.median(times))
    s.log(f"the law's update: {med * 1e3:.2f} ms median on this computer ({med / period_s:.0%} of the "
          f"{period_s * 1e3:g} ms period)")
    if med > COMPUTE_SHARE_MAX * period_s:
        raise BridgeError(
            f"this computer cannot hold {cfg.rate_hz:g} Hz: the law's update ({cfg.controller}) takes {med * 1e3:.2f} ms "
            f"(median of {COMPUTE_DRY_RUNS} on the current estimate), more than {COMPUTE_SHARE_MAX:.0%} of the "
            f"{period_s * 1e3:g} ms period; lower --rate, choose a lighter --controller or free the CPU")
    return med


def verify_rates(s: Session, cfg, rate_hz: float) -> None:
    for attempt in range(RATE_CHECK_WINDOWS):
        achieved = _measure_rates(s, cfg.rate_check_s)
        if min(achieved.values()) >= 0.8 * rate_hz:
            break
        if attempt + 1 < RATE_CHECK_WINDOWS:
            s.log("telemetry short of the rate in one window (" + ", ".join(f"{v:.1f} Hz" for v in achieved.values())
                  + "): measuring again")
    for n, label in (("Attitude", "ATTITUDE"), ("LocalPosition", "LOCAL_POSITION_NED")):
        if achieved[n] < 0.8 * rate_hz:
            baud = serial_baud(cfg)
            raise BridgeError(f"{label} arrives at {achieved[n]:.1f} Hz, requested {rate_hz:g} Hz (need >= 80 %): "
                              + (f"on {cfg.connect} at {baud} baud the link may be too slow (SERIALn_BAUD), "
                                 if baud else "link too slow, ")
                              + "the autopilot ignores SET_MESSAGE_INTERVAL, or another ground station "
                              "keeps resetting the stream rates (REQUEST_DATA_STREAM; MAVProxy: --streamrate -1); "
                              "lower --rate")
        s.log(f"{label}: {achieved[n]:.1f} Hz (requested {rate_hz:g} Hz)")


def check_virtual_rc(s: Session, cfg, ap: Autopilot, params: dict[str, float | None]) -> None:
    """The virtual RC replaces the pilot's transmitter: the autopilot itself must say it is a simulator,
    whatever the link (MAVProxy on loopback may forward a real aircraft); else --confirm-virtual-rc."""
    evidence = ap.simulator_evidence(params)
    if evidence is not None:
        s.log(f"virtual RC: the autopilot is a simulator: {evidence}")
        return
    if not cfg.confirm_virtual_rc:
        raise BridgeError("--virtual-rc refused: the autopilot does not say it is a simulator (no SIM_SPEEDUP "
                          "parameter), so this is a real aircraft whose pilot the virtual RC would replace; add "
                          "--confirm-virtual-rc only if there is really no transmitter (a bench with the rotor off)")
    s.log("virtual RC on a real aircraft, confirmed by --confirm-virtual-rc")
    s.event("info", "virtual RC confirmed on a real aircraft")


def check_mission_from_takeoff(s: Session, cfg, envelope, g_m_s2: float) -> None:
    """The mission as it will start (at the take-off height above the current point) fits the envelope."""
    est = s.estimator.estimate()
    start = np.array(est.pos_ned_m, dtype=float)
    if cfg.takeoff_alt_m is not None:
        home_z = s.vehicle.home.pos_ned_m[2] if s.vehicle.home is not None else 0.0
        start[2] = home_z - cfg.takeoff_alt_m
    try:
        mission = make_mission(cfg.mission, start, float(est.euler_rad[2]), cfg.duration_s, cfg.yaw, envelope)
    except MissionError as exc:
        raise BridgeError(f"mission: {exc}") from None
    if mission.note:
        s.log(f"mission {mission.name}: {mission.note}")
    problems = check_envelope(mission, envelope, g_m_s2)
    if problems:
        where = f"{cfg.takeoff_alt_m:g} m above home" if cfg.takeoff_alt_m is not None else "the current position"
        raise BridgeError(f"mission '{mission.name}' from {where} does not fit the envelope: " + "; ".join(problems))


def run(s: Session, cfg, envelope, g_m_s2: float, telemetry_rate_hz: float, state: StartupState,
        profile_name: str = "PROFILE", channels: dict[str, int] | None = None, law=None) -> None:
    """Steps 1-5, recording in ``state`` what was found and done; BridgeError on any failure.
    ``channels``: the profile's actuator channels (servo-level output: their SERVOn_FUNCTION is checked);
    ``law``: the controller the loop will run (None: the autopilot's own position controller)."""
    ap = state.autopilot = connect(s, cfg)
    names = list(dict.fromkeys(ap.startup_params(cfg.output, cfg.virtual_rc)
                               + setup.required_params(s.flavour, cfg.output, channels)))
    params = s.read_params(names, cfg.step_timeout_s) if names else {}
    if cfg.virtual_rc:
        check_virtual_rc(s, cfg, ap, params)
    known = {k: v for k, v in params.items() if v is not None}
    problems = setup.setup_problems(s.flavour, cfg.output, known, channels)
    if problems:
        raise BridgeError("the autopilot is not set up for this flight: " + "; ".join(problems)
                          + f". Run: heliflight setup --connect {cfg.connect} --profile {profile_name} --output {cfg.output} --apply")
    wait_estimate(s, cfg, ap, telemetry_rate_hz)
    verify_rates(s, cfg, telemetry_rate_hz)
    check_mission_from_takeoff(s, cfg, envelope, g_m_s2)
    if law is not None and not cfg.lockstep:
        check_compute(s, cfg, law)

    pilot = ap.pilot_for(s, cfg, params)
    mode, why = ap.choose_fallback(s, cfg, params, pilot)
    state.fallback_mode = mode
    s.log(f"fallback (failsafe and mission end): {why}")
    s.event("info", f"fallback {mode}", why=why)

    if cfg.arm and not s.ap_armed:
        arm(s, cfg, ap, pilot)
        state.we_armed = True
    if not s.ap_armed:
        raise BridgeError("vehicle is not armed: arm it (pilot) or pass --arm")
    if cfg.takeoff_alt_m is not None:
        if state.we_armed:
            ap.run_up(pilot)
        takeoff(s, cfg, ap, cfg.takeoff_alt_m)


def arm(s: Session, cfg, ap: Autopilot, pilot) -> None:
    ap.before_arm(s, cfg, pilot)
    s.log("arming")
    s.command("arming", lambda: s.link.arm(True), mavlink.MAV_CMD_COMPONENT_ARM_DISARM, cfg.step_timeout_s)
    s.wait("the HEARTBEAT to report armed", lambda: s.ap_armed, cfg.step_timeout_s)


class TakeoffSettle:
    """When a take-off is done: over the last ``TAKEOFF_SETTLE_S`` the mean height is within
    ``TAKEOFF_TOL_M`` of the target and the mean climb below ``TAKEOFF_CLIMB_TOL_M_S`` (means: in
    SIM_WIND turbulence 2 the firmware's instantaneous climb rate swings +-1 m/s about zero), and
    every horizontal speed below ``TAKEOFF_SPEED_TOL_M_S`` (a sway is slow: its mean can pass zero)."""

    def __init__(self, height_m: float):
        self.height_m = float(height_m)
        self._w: list[tuple[float, float, float, float]] = []  # (t_s, height_m, climb_m_s, speed_m_s)

    def add(self, t_s: float, height_m: float, vel_ned_m_s) -> bool:
        if self._w and t_s <= self._w[-1][0]:
            return self._settled()
        v = [float(x) for x in vel_ned_m_s]
        self._w.append((float(t_s), float(height_m), -v[2], math.hypot(v[0], v[1])))
        while len(self._w) > 1 and self._w[1][0] <= t_s - TAKEOFF_SETTLE_S:
            self._w.pop(0)
        return self._settled()

    def _settled(self) -> bool:
        w = self._w
        if len(w) < 2 or w[-1][0] - w[0][0] < TAKEOFF_SETTLE_S - 1e-9:
            return False
        n = len(w)
        return (abs(sum(x[1] for x in w) / n - self.height_m) <= TAKEOFF_TOL_M
                and abs(sum(x[2] for x in w) / n) <= TAKEOFF_CLIMB_TOL_M_S
                and max(x[3] for x in w) <= TAKEOFF_SPEED_TOL_M_S)


def takeoff(s: Session, cfg, ap: Autopilot, height_m: float) -> None:
    """The autopilot's own NAV_TAKEOFF (ArduPilot: in GUIDED, whoever armed)."""
    ap.before_takeoff(s, cfg)
    s.log(f"taking off to {height_m:.1f} m above home")
    s.command("take-off", lambda: s.link.takeoff(ap.takeoff_param_m(s, height_m)), mavlink.MAV_CMD_NAV_TAKEOFF,
              cfg.step_timeout_s)
    settle = TakeoffSettle(height_m)

    def done() -> bool:
        est = s.estimator.estimate()
        return settle.add(est.t_s, s.height_above_home_m(), est.vel_ned_m_s)

    def progress() -> str:
        est = s.estimator.estimate()
        v = est.vel_ned_m_s
        return (f"height {s.height_above_home_m():.2f} m, climb {-float(v[2]):.2f} m/s, "
                f"horizontal speed {math.hypot(float(v[0]), float(v[1])):.2f} m/s, mode {s.ap_mode}")

    s.wait(f"take-off to {height_m:.1f} m (over {TAKEOFF_SETTLE_S:g} s: mean height within {TAKEOFF_TOL_M} m, "
           f"mean |climb| < {TAKEOFF_CLIMB_TOL_M_S} m/s, horizontal speed < {TAKEOFF_SPEED_TOL_M_S} m/s)", done,
           cfg.takeoff_timeout_s, progress)
    s.log(f"take-off done: {progress()}")
    s.event("info", "take-off done", height_m=s.height_above_home_m())
