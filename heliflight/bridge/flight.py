"""The bridge: link -> estimate -> controller -> safety -> output -> link, with start-up and hand-back.

Start-up (issue 4, item 2; every step logs a clear message and aborts cleanly on its timeout):
  1. wait for the autopilot HEARTBEAT (ArduPilot or PX4; sysid/compid become the target);
     from here on we send our own HEARTBEAT at 1 Hz from the loop thread (so it stops if we hang);
  2. request ATTITUDE and LOCAL_POSITION_NED with MAV_CMD_SET_MESSAGE_INTERVAL, verify the
     achieved rates (in telemetry time) and that the position estimate is valid;
  3. rates output on ArduPilot: read GUID_OPTIONS (PARAM_REQUEST_READ), refuse unless bit 3 (8);
  4. optionally arm and take off; check the armed state;
  5. build the mission from the current position and check it against the envelope;
  6. stream setpoints, request GUIDED (ArduPilot) or, after > 1 s of streaming, OFFBOARD (PX4);
     the mission clock starts when the HEARTBEAT confirms the mode (the law is reset there).
Hand-back: stop streaming at once, release RC overrides; on a failsafe or at mission end request
the fallback mode (LOITER/HOLD or LAND) and confirm it; if the pilot/autopilot changed the mode,
only stop. Every step, decision and reason goes to the log and the flight record.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from heliflight.control.registry import make_controller
from heliflight.bridge.estimate import Estimator
from heliflight.bridge.link import (
    Attitude, AttitudeQuaternion, CommandAck, Heartbeat, LocalPosition, Link, LinkError, OUR_COMPID, OUR_SYSID,
    ParamValue, StatusText, canonical_mode, enable_signing, mavlink,
)
from heliflight.bridge.loop import FixedRateScheduler, LockstepScheduler
from heliflight.bridge.missions import MissionError, check_envelope, make_mission
from heliflight.bridge.output import Output
from heliflight.bridge.safety import Action, CycleInputs, Decision, Envelope, FailsafeMonitor, State
from heliflight.types import DISTURBANCE_NAMES, INPUT_NAMES

GUID_OPTIONS_DIRECT_THRUST = 8  # ArduPilot GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is collective
RECORD_FIELDS = (
    ["t_s"]
    + [f"est.pos_ned_m.{a}" for a in "xyz"] + [f"est.vel_ned_m_s.{a}" for a in "xyz"]
    + [f"est.euler_rad.{a}" for a in ("roll", "pitch", "yaw")] + [f"est.rates_frd_rad_s.{a}" for a in "pqr"]
    + [f"ref.pos_ned_m.{a}" for a in "xyz"] + ["ref.yaw_rad"]
    + [f"cmd.u_rad.{n}" for n in INPUT_NAMES] + [f"cmd.sat.{n}" for n in INPUT_NAMES]
    + [f"cmd.rates_sp_frd_rad_s.{a}" for a in "pqr"] + ["cmd.thrust_per_mass_m_s2"]
    + [f"obs.d_hat.{n}" for n in DISTURBANCE_NAMES]
    + ["loop.period_s", "loop.overrun", "loop.latency_s", "tel.age_s"]
)
TRUTH_FIELDS = [f"truth.d.{n}" for n in DISTURBANCE_NAMES] + [f"truth.pos_ned_m.{a}" for a in "xyz"]


class BridgeError(RuntimeError):
    """Start-up aborted (or the bridge refused to fly); the message says which step and why."""


@dataclass
class BridgeConfig:
    connect: str
    mission: str = "figure8"
    output: str = "rates"
    rate_hz: float = 100.0
    controller: str = "bbs-gpio"
    baud: int = 921600
    record_path: str | None = None
    arm: bool = False
    takeoff_alt_m: float | None = None
    lockstep: bool = False
    duration_s: float | None = None
    yaw: str = "auto"
    fallback_mode: str = "LOITER"
    telemetry_timeout_s: float = 0.1
    heartbeat_timeout_s: float = 1.5
    telemetry_rate_hz: float | None = None  # default: twice the loop rate, at most 400 Hz
    connect_timeout_s: float = 10.0
    step_timeout_s: float = 5.0
    mode_timeout_s: float = 3.0
    takeoff_timeout_s: float = 60.0
    lockstep_timeout_s: float = 1.0
    px4_prestream_s: float = 1.2
    rate_check_s: float = 1.0
    source: str = "hardware"
    slew_full_travel_s: float = 0.2  # actuator slew limit: full travel in this time (servo speed class)
    input_delay_s: float = 0.0  # telemetry latency + actuator delay: observers pair inputs with measurements
    signing_key: bytes | None = None  # MAVLink 2 signing (32-byte secret): sign all, accept only signed


@dataclass
class FlightResult:
    flavour: str
    completed: bool
    failsafe: str | None  # reason of a failsafe / stop, None if the mission completed
    action: str  # "mission complete" | "failsafe" | "stop"
    fallback_mode: str | None
    fallback_confirmed: bool | None
    loop: dict
    t_s: np.ndarray
    x: np.ndarray  # (N, 12) estimate (or truth when a truth source was given)
    ref_pos_ned_m: np.ndarray
    ref_yaw_rad: np.ndarray
    u_rad: np.ndarray
    u_sat: np.ndarray
    d_hat: np.ndarray
    d_true: np.ndarray
    handback_wall_s: float = math.nan
    last_setpoint_wall_s: float = math.nan
    t0_tel_s: float = math.nan  # autopilot telemetry time at take-over (mission t = 0)
    mission: object = None  # the Mission flown
    events: list = field(default_factory=list)


TruthFn = Callable[[], tuple]  # () -> (rigid12, d6)


@dataclass
class _Flight:
    """Loop state of one flight (between ticks)."""

    output: Output
    ctrl: object
    target_mode: str
    t_stream0: float
    last_t: float
    last_tick_t: float = math.nan
    active: bool = False
    mode_requested_at: float | None = None
    prev_tick: float | None = None
    overruns_seen: int = 0


class Bridge:
    """One flight: ``run()`` does start-up, the mission and the hand-back; returns a FlightResult."""

    def __init__(self, profile, cfg: BridgeConfig, log: Callable[[str], None] = print, truth: TruthFn | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.profile, self.cfg, self._log, self.truth, self.clock = profile, cfg, log, truth, clock
        self.envelope = Envelope.from_profile(profile)
        self.estimator = Estimator()
        self.monitor = FailsafeMonitor(cfg.telemetry_timeout_s, cfg.heartbeat_timeout_s)
        self.link: Link | None = None
        self.flavour = "unknown"
        self.ap_mode = ""
        self.ap_armed = False
        self.hb_rx_s = -math.inf
        self.hb_rx_tel_s = -math.inf
        self._hb_tx_tel_s = -math.inf
        self.acks: dict[int, int] = {}
        self.params: dict[str, float] = {}
        self.counts: dict[str, list] = {}
        self.events: list[tuple] = []  # (tel time or nan, kind, message, data)
        self.last_setpoint_wall_s = math.nan
        self.handback_wall_s = math.nan
        self._rec = None
        self._t0_tel = math.nan
        self._rows: list = []
        self._rejections_logged = 0
        self._t_commanding = False
        self._output: Output | None = None
        self._fallback: tuple[str | None, bool | None] = (None, None)
        self._mission = None

    # -- logging / events --------------------------------------------------------------------

    def log(self, msg: str) -> None:
        self._log(f"[bridge] {msg}")

    def _event(self, kind: str, message: str, **data) -> None:
        t = self.estimator.position_time_s
        self.events.append((t, kind, message, data))
        if self._rec is not None:
            self._rec.write_event(t - self._t0_tel, kind, message, **data)

    # -- I/O pump ----------------------------------------------------------------------------

    def _pump(self, timeout_s: float) -> None:
        """Receive and dispatch one message (waiting up to timeout_s); send our heartbeat when due."""
        msg = self.link.recv(max(0.0, timeout_s))
        now = self.clock()
        t_tel = self.estimator.position_time_s
        if self.link.heartbeat_due() or (self.cfg.lockstep and t_tel - self._hb_tx_tel_s >= 1.0):
            self.link.send_heartbeat()
            self._hb_tx_tel_s = t_tel
        if msg is None:
            return
        if isinstance(msg, (Attitude, AttitudeQuaternion, LocalPosition)):
            name = type(msg).__name__
            why = {Attitude: self.estimator.on_attitude, AttitudeQuaternion: self.estimator.on_attitude_quaternion,
                   LocalPosition: self.estimator.on_local_position}[type(msg)](msg, now)
            self.counts.setdefault(name, []).append(msg.time_boot_ms * 1e-3)
            if why and (self._rejections_logged < 5 or self.estimator.rejected % 100 == 0):
                self._rejections_logged += 1
                self.log(f"telemetry rejected: {why}")
                self._event("info", f"telemetry rejected: {why}")
        elif isinstance(msg, Heartbeat):
            self._on_heartbeat(msg, now)
        elif isinstance(msg, CommandAck):
            self.acks[msg.command] = msg.result
        elif isinstance(msg, ParamValue):
            self.params[msg.name] = msg.value
        elif isinstance(msg, StatusText):
            self.log(f"autopilot says: {msg.text}")
            self._event("statustext", msg.text, severity=msg.severity)

    def _on_heartbeat(self, hb: Heartbeat, now: float) -> None:
        if hb.is_gcs or (hb.sysid, hb.compid) == (OUR_SYSID, OUR_COMPID) or hb.flavour == "other":
            return
        if self.flavour == "unknown":
            self.flavour = hb.flavour
            self.link.set_target(hb.sysid, hb.compid)
        elif (hb.sysid, hb.compid) != (self.link.target_system, self.link.target_component):
            return
        self.hb_rx_s = now
        self.hb_rx_tel_s = self.estimator.position_time_s
        if hb.mode != self.ap_mode:
            if self.ap_mode:
                self.log(f"autopilot mode {self.ap_mode} -> {hb.mode}")
            self._event("mode", hb.mode, previous=self.ap_mode)
            self.ap_mode = hb.mode
        if hb.armed != self.ap_armed:
            self.ap_armed = hb.armed
            self._event("arm" if hb.armed else "disarm", "armed" if hb.armed else "disarmed")

    def _wait(self, what: str, done: Callable[[], bool], timeout_s: float) -> None:
        deadline = self.clock() + timeout_s
        while not done():
            now = self.clock()
            if now >= deadline:
                raise BridgeError(f"timed out after {timeout_s:.1f} s waiting for {what}")
            self._pump(min(0.05, deadline - now))

    def _command(self, what: str, send: Callable[[], None], command_id: int, timeout_s: float) -> None:
        """Send a COMMAND_LONG and wait for its COMMAND_ACK; raise BridgeError unless accepted."""
        self.acks.pop(command_id, None)
        send()
        self._wait(f"COMMAND_ACK of {what}", lambda: command_id in self.acks, timeout_s)
        if self.acks[command_id] != mavlink.MAV_RESULT_ACCEPTED:
            raise BridgeError(f"autopilot rejected {what} (MAV_RESULT {self.acks[command_id]})")

    def _request_mode(self, name: str) -> None:
        self.acks.pop(mavlink.MAV_CMD_DO_SET_MODE, None)
        self.link.set_mode(self.flavour, name)

    def _mode_is(self, name: str) -> bool:
        return self.ap_mode == canonical_mode(self.flavour, name)

    # -- start-up ----------------------------------------------------------------------------

    def _startup(self) -> None:
        cfg = self.cfg
        self.log(f"connecting to {cfg.connect}; waiting up to {cfg.connect_timeout_s:.0f} s for an autopilot HEARTBEAT")
        self.link.send_heartbeat()
        self._wait("the autopilot HEARTBEAT (is the autopilot on this link? right port/baud?)",
                   lambda: self.flavour != "unknown", cfg.connect_timeout_s)
        self.log(f"autopilot: {'ArduPilot' if self.flavour == 'ardupilot' else 'PX4'} sysid {self.link.target_system} "
                 f"compid {self.link.target_component}, mode {self.ap_mode}, {'armed' if self.ap_armed else 'disarmed'}")
        self._event("info", f"autopilot {self.flavour}", sysid=self.link.target_system, compid=self.link.target_component)

        rate = self._telemetry_rate_hz()
        for name in ("ATTITUDE", "LOCAL_POSITION_NED"):
            self._command(f"SET_MESSAGE_INTERVAL {name} {rate:g} Hz",
                          lambda n=name: self.link.request_message_interval(n, rate),
                          mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, cfg.step_timeout_s)
        self._verify_rates(rate)
        self._wait("a valid position estimate (LOCAL_POSITION_NED and ATTITUDE with finite, plausible values)",
                   lambda: self.estimator.ready, cfg.step_timeout_s)
        self.log(f"position estimate valid: NED {np.round(self.estimator.estimate().pos_ned_m, 2).tolist()} m")

        if cfg.output == "rates" and self.flavour == "ardupilot":
            self.params.pop("GUID_OPTIONS", None)
            self.link.request_param("GUID_OPTIONS")
            self._wait("PARAM_VALUE GUID_OPTIONS", lambda: "GUID_OPTIONS" in self.params, cfg.step_timeout_s)
            opts = int(self.params["GUID_OPTIONS"])
            if not opts & GUID_OPTIONS_DIRECT_THRUST:
                raise BridgeError(
                    f"rates output refused: ArduPilot GUID_OPTIONS = {opts} has bit 3 (8) clear, so SET_ATTITUDE_TARGET "
                    f"thrust would be a climb-rate demand, not collective. Set GUID_OPTIONS = {opts | 8} on the autopilot "
                    f"or use --output actuators.")
            self.log(f"GUID_OPTIONS = {opts}: bit 3 set, thrust is direct collective")

        if cfg.arm and not self.ap_armed:
            if cfg.takeoff_alt_m is not None and self.flavour == "ardupilot":
                self._switch_mode("GUIDED")
            self.log("arming")
            self._command("arming", lambda: self.link.arm(True), mavlink.MAV_CMD_COMPONENT_ARM_DISARM, cfg.step_timeout_s)
            self._wait("the HEARTBEAT to report armed", lambda: self.ap_armed, cfg.step_timeout_s)
        if not self.ap_armed:
            raise BridgeError("vehicle is not armed: arm it (pilot) or pass --arm")
        if cfg.takeoff_alt_m is not None:
            self._takeoff(cfg.takeoff_alt_m)

    def _telemetry_rate_hz(self) -> float:
        """Telemetry at twice the loop rate halves the mean sample age at a tick (phase margin of
        the law's inner attitude loop); lockstep needs only the step markers."""
        cfg = self.cfg
        if cfg.telemetry_rate_hz:
            return cfg.telemetry_rate_hz
        return cfg.rate_hz if cfg.lockstep else min(2.0 * cfg.rate_hz, 400.0)

    def _verify_rates(self, rate_hz: float) -> None:
        for n in ("Attitude", "LocalPosition"):
            self.counts[n] = []
        t_end = self.clock() + self.cfg.rate_check_s
        self._wait("telemetry for the rate check", lambda: self.clock() >= t_end, self.cfg.rate_check_s + 1.0)
        for n, label in (("Attitude", "ATTITUDE"), ("LocalPosition", "LOCAL_POSITION_NED")):
            ts = self.counts[n]
            achieved = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0
            if achieved < 0.8 * rate_hz:
                raise BridgeError(f"{label} arrives at {achieved:.1f} Hz, requested {rate_hz:g} Hz (need >= 80 %): "
                                  f"link too slow or autopilot ignores SET_MESSAGE_INTERVAL; lower --rate")
            self.log(f"{label}: {achieved:.1f} Hz (requested {rate_hz:g} Hz)")

    def _switch_mode(self, name: str) -> None:
        self.log(f"requesting mode {name}")
        self._request_mode(name)
        self._wait(f"the HEARTBEAT to confirm mode {name} (now {self.ap_mode})", lambda: self._mode_is(name),
                   self.cfg.mode_timeout_s)

    def _takeoff(self, alt_m: float) -> None:
        home_up = -float(self.estimator.estimate().pos_ned_m[2])
        self.log(f"taking off to {alt_m:.1f} m")
        self._command("takeoff", lambda: self.link.takeoff(alt_m), mavlink.MAV_CMD_NAV_TAKEOFF, self.cfg.step_timeout_s)
        target = home_up + 0.9 * alt_m if home_up < 0.5 else 0.9 * alt_m
        self._wait(f"take-off to {alt_m:.1f} m", lambda: -float(self.estimator.estimate().pos_ned_m[2]) >= target,
                   self.cfg.takeoff_timeout_s)
        self.log(f"take-off done, altitude {-float(self.estimator.estimate().pos_ned_m[2]):.1f} m")

    # -- flight ------------------------------------------------------------------------------

    def _open_record(self, mission_name: str, duration_s: float) -> None:
        if not self.cfg.record_path:
            return
        from heliflight.recorder import RecordWriter

        fields = list(RECORD_FIELDS) + (TRUTH_FIELDS if self.truth else [])
        meta = {
            "controller": self.cfg.controller if self.cfg.output != "position" else "autopilot-position",
            "airframe": self.profile.name, "mission": mission_name, "source": self.cfg.source,
            "u_min_rad": list(map(float, self.profile.u_min_rad)), "u_max_rad": list(map(float, self.profile.u_max_rad)),
            "segments": [{"name": mission_name, "t_start_s": 0.0, "t_end_s": duration_s}],
            "output": self.cfg.output, "flavour": self.flavour, "rate_hz": self.cfg.rate_hz, "lockstep": self.cfg.lockstep,
        }
        self._rec = RecordWriter(self.cfg.record_path, fields, meta)
        for t, kind, message, data in self.events:
            self._rec.write_event(t - self._t0_tel if math.isfinite(t - self._t0_tel) else 0.0, kind, message, **data)

    def run(self) -> FlightResult:
        cfg = self.cfg
        try:
            self.link = Link(cfg.connect, cfg.baud, clock=self.clock)
            if cfg.signing_key is not None:
                enable_signing(self.link, cfg.signing_key)
        except LinkError as exc:
            raise BridgeError(str(exc)) from None
        outcome: Decision | None = None
        stats = None
        try:
            self._startup()
            outcome, stats = self._fly()
        except KeyboardInterrupt:
            outcome = Decision(Action.FAILSAFE, "interrupted (Ctrl-C)")
            self._handback(outcome)
            raise
        except BridgeError as exc:
            self.log(f"aborted: {exc}")
            self._event("failsafe" if self.monitor.state is State.ACTIVE else "info", f"aborted: {exc}")
            if self._t_commanding:  # streaming started: stop it; request the fallback only if we had control
                took_over = self.monitor.state is not State.STARTING
                self._handback(Decision(Action.FAILSAFE if took_over else Action.STOP, str(exc)))
            raise
        except Exception as exc:
            outcome = Decision(Action.FAILSAFE, f"bridge crashed: {type(exc).__name__}: {exc}")
            self._handback(outcome)
            raise
        finally:
            if self._rec is None and cfg.record_path and self.events:
                self._open_record(cfg.mission, 0.0)
            if self._rec is not None:
                self._rec.close()
            self.link.close()
        return self._result(outcome, stats)

    def _make_mission(self):
        """The mission from the current position, checked against the envelope (BridgeError if not)."""
        cfg = self.cfg
        est = self.estimator.estimate()
        try:
            mission = make_mission(cfg.mission, est.pos_ned_m, float(est.euler_rad[2]), cfg.duration_s, cfg.yaw)
        except MissionError as exc:
            raise BridgeError(f"mission: {exc}") from None
        problems = check_envelope(mission, self.envelope, float(self.profile.physics.get("gravity_m_s2", 9.81)))
        if problems:
            raise BridgeError(f"mission '{mission.name}' does not fit the envelope of {self.profile.source_path}: "
                              + "; ".join(problems))
        return mission

    def _fly(self):
        """Stream setpoints, take over, fly the mission; returns (Decision, LoopStats) after hand-back."""
        cfg = self.cfg
        mission = self._mission = self._make_mission()
        self.log(f"mission {mission.name}: {mission.duration_s:.1f} s from NED "
                 f"{np.round(self.estimator.estimate().pos_ned_m, 2).tolist()} m, within the envelope")
        output = self._output = Output(cfg.output, self.flavour, self.profile, self.envelope, cfg.slew_full_travel_s)
        f = _Flight(
            output=output, ctrl=make_controller(cfg.controller, self.profile) if output.uses_law else None,
            target_mode="GUIDED" if self.flavour == "ardupilot" else "OFFBOARD",
            t_stream0=self.estimator.position_time_s, last_t=self.estimator.position_time_s,
        )
        if f.ctrl is not None and cfg.input_delay_s > 0 and hasattr(f.ctrl, "set_measurement_delay"):
            f.ctrl.set_measurement_delay(cfg.input_delay_s)
        if cfg.lockstep:
            self._quiet_position_stream()
            f.last_t = self.estimator.position_time_s
            sched = LockstepScheduler(cfg.rate_hz, lambda: self.estimator.position_time_s > f.last_tick_t,
                                      cfg.lockstep_timeout_s, self.clock)
            f.last_tick_t = f.last_t
        else:
            sched = FixedRateScheduler(cfg.rate_hz, self.clock)
        self._t_commanding = True
        self.log(f"streaming {cfg.output} setpoints at {cfg.rate_hz:g} Hz{' (lockstep)' if cfg.lockstep else ''}; "
                 + ("switching to GUIDED" if f.target_mode == "GUIDED" else f"OFFBOARD after {cfg.px4_prestream_s:.1f} s"))
        sched.start()
        while True:
            tick = sched.wait_next(self._pump)
            if tick is None:
                d = self.monitor.trip(Action.FAILSAFE, f"lockstep: no telemetry step for {cfg.lockstep_timeout_s:.2f} s")
            else:
                d = self._cycle(f, sched)
            if d is not None:
                return self._handback(d), sched.stats

    def _cycle(self, f: "_Flight", sched) -> Decision | None:
        """One tick: handshake, safety decision, law, limits, send, record. A Decision ends the flight."""
        cfg = self.cfg
        now = self.clock()
        est = self.estimator.estimate()
        t_tel = est.t_s
        new = t_tel > f.last_t or (cfg.lockstep and sched.stats.cycles == 1)  # lockstep kick-off tick
        hb_age = now - self.hb_rx_s
        if cfg.lockstep:  # the SITL may run slower or faster than the wall clock
            f.last_tick_t = t_tel
            hb_age = min(hb_age, t_tel - self.hb_rx_tel_s)
        if not f.active:
            self._handshake(f, t_tel, now)
        violation = self.envelope.violation(est) if f.active and new else None
        d = self.monitor.evaluate(CycleInputs(now, self.estimator.age_s(now), hb_age, self._mode_is(f.target_mode),
                                              self.ap_mode, new, violation, t_tel))
        if d.action in (Action.STOP, Action.FAILSAFE):
            return d
        period = now - f.prev_tick if f.prev_tick is not None else math.nan
        f.prev_tick = now
        if d.action is Action.HOLD:  # no new sample: keep the stream alive, do not step the law
            if f.output.last is not None:
                f.output.last.send(self.link, int(round(t_tel * 1e3)))
                self.last_setpoint_wall_s = self.clock()
            return None
        dt = min(max(t_tel - f.last_t, 1e-4), 0.1) if math.isfinite(f.last_t) else 1.0 / cfg.rate_hz
        f.last_t = t_tel
        t_m = t_tel - self._t0_tel if f.active else 0.0
        mission = self._mission
        ref = mission.trajectory(min(t_m, mission.duration_s))
        cmd = None
        try:
            if f.ctrl is not None:
                cmd = f.ctrl.update(est, ref, dt)
                sp = f.output.from_command(cmd, dt)
                if not np.allclose(sp.u_applied_rad, cmd.u_rad, rtol=0.0, atol=1e-9):
                    f.ctrl.feedback_applied(sp.u_applied_rad)  # observers see what the servos do
            else:
                sp = f.output.from_reference(ref)
        except (ValueError, ZeroDivisionError, FloatingPointError) as exc:
            return self.monitor.trip(Action.FAILSAFE, f"controller/output fault: {exc}")
        truth = self.truth() if (self.truth is not None and f.active) else None  # before the SITL steps on
        sp.send(self.link, int(round(t_tel * 1e3)))
        self.last_setpoint_wall_s = self.clock()
        latency = self.last_setpoint_wall_s - self.estimator.rx_time_s()
        sched.stats.latencies_s.append(latency)
        if f.active:
            overrun = sched.stats.overruns > f.overruns_seen
            f.overruns_seen = sched.stats.overruns
            self._record(t_m, est, ref, cmd, sp, f.ctrl, period, overrun, latency, now, truth)
            if t_m >= mission.duration_s:
                return Decision(Action.COMPLETE, "mission complete")
        return None

    def _handshake(self, f: "_Flight", t_tel: float, now: float) -> None:
        """Request GUIDED at once / OFFBOARD after the pre-stream; take over when the HEARTBEAT confirms."""
        cfg = self.cfg
        if f.mode_requested_at is None:
            if f.target_mode == "GUIDED" or t_tel - f.t_stream0 >= cfg.px4_prestream_s:
                self.log(f"requesting mode {f.target_mode}")
                self._request_mode(f.target_mode)
                f.mode_requested_at = now
        elif self._mode_is(f.target_mode):
            mission = self._mission = self._make_mission()  # from the take-over position
            f.active = True
            self._t0_tel = t_tel
            self.monitor.activate()
            if f.ctrl is not None:
                f.ctrl.reset()
            f.output.reset()
            self._open_record(mission.name, mission.duration_s)
            self.log(f"{f.target_mode} confirmed: flying {mission.name} "
                     f"({cfg.controller if f.ctrl else 'autopilot position controller'})")
            self._event("info", f"take-over in {f.target_mode}", t_tel_s=t_tel)
        elif now - f.mode_requested_at > cfg.mode_timeout_s:
            raise BridgeError(f"autopilot did not switch to {f.target_mode} within {cfg.mode_timeout_s:.1f} s "
                              f"(still {self.ap_mode}); ack {self.acks.get(mavlink.MAV_CMD_DO_SET_MODE)}")

    def _quiet_position_stream(self) -> None:
        """Lockstep: stop the free-run LOCAL_POSITION_NED stream so only step markers remain.

        Otherwise free-run samples still in flight when streaming starts would each answer with
        an extra setpoint, and the loop would run one SITL step behind for the whole flight.
        """
        self._command("SET_MESSAGE_INTERVAL LOCAL_POSITION_NED off", lambda: self.link.stop_message("LOCAL_POSITION_NED"),
                      mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, self.cfg.step_timeout_s)
        seen = {"t": self.estimator.position_time_s, "rx": self.clock()}

        def quiet() -> bool:
            if self.estimator.position_time_s != seen["t"]:
                seen["t"], seen["rx"] = self.estimator.position_time_s, self.clock()
            return self.clock() - seen["rx"] > 0.05

        self._wait("the free-run position stream to stop", quiet, self.cfg.step_timeout_s)

    def _record(self, t_m, est, ref, cmd, sp, ctrl, period, overrun: bool, latency, now, truth) -> None:
        d_hat = np.full(6, np.nan)
        if ctrl is not None:
            st = ctrl.observer_status()
            if st is not None and tuple(st.names) == DISTURBANCE_NAMES:
                d_hat = st.d_hat
        if cmd is not None:
            u, rates, tm = sp.u_applied_rad, cmd.rates_sp_frd_rad_s, cmd.thrust_per_mass_m_s2
            if sp.kind == "rates":  # only the collective is ours; the autopilot's rate loop sets the rest
                u = np.array([u[0], np.nan, np.nan, np.nan])
        else:
            u, rates, tm = np.full(4, np.nan), np.full(3, np.nan), math.nan
        x = np.concatenate((est.pos_ned_m, est.vel_ned_m_s, est.euler_rad, est.rates_frd_rad_s))
        d_true = np.full(6, np.nan)
        truth_pos = None
        if truth is not None:
            rigid, d_true = truth
            rigid = np.asarray(rigid, dtype=float)
            d_true = np.asarray(d_true, dtype=float)
            truth_pos = rigid[0:3]
            x = rigid
        self._rows.append((t_m, x, ref.pos_ned_m[0].copy(), float(ref.yaw_rad[0]), np.array(u), sp.saturated, d_hat.copy(), d_true))
        if self._rec is None:
            return
        vals = [t_m, *est.pos_ned_m, *est.vel_ned_m_s, *est.euler_rad, *est.rates_frd_rad_s, *ref.pos_ned_m[0],
                float(ref.yaw_rad[0]), *u, *(float(s) for s in sp.saturated), *rates, tm, *d_hat,
                period, float(overrun), latency, self.estimator.age_s(now)]
        if truth is not None:
            vals += [*d_true, *truth_pos]
        self._rec.write_cycle(vals)

    # -- hand-back ---------------------------------------------------------------------------

    def _handback(self, d: Decision) -> Decision:
        """Stop streaming (already: no setpoint is sent after this), release overrides, fall back."""
        self.handback_wall_s = self.clock()
        self._t_commanding = False
        try:
            if self._output is not None:
                self._output.release(self.link)
            if self.cfg.lockstep:  # give the free-run position stream back
                self.link.request_message_interval("LOCAL_POSITION_NED", self._telemetry_rate_hz())
        except OSError as exc:  # a dead link: nothing more to send; the autopilot's own failsafe applies
            self.log(f"link error during hand-back: {exc}")
        reason = d.reason
        if d.action is Action.STOP:
            self.log(f"hand-back: {reason}")
            self._event("failsafe", reason, action="stop", mode=self.ap_mode)
            self._fallback = (None, None)
            return d
        fb = self.cfg.fallback_mode
        if d.action is Action.COMPLETE:
            self.log(f"mission complete: handing back in {fb}")
            self._event("info", "mission complete", fallback=fb)
        else:
            t_m = self.estimator.position_time_s - self._t0_tel
            self.log(f"FAILSAFE{f' at t = {t_m:.2f} s' if math.isfinite(t_m) else ''}: {reason}; requesting {fb}")
            self._event("failsafe", reason, action="failsafe", fallback=fb)
        confirmed = False
        try:
            self._request_mode(fb)
            self._wait(f"the HEARTBEAT to confirm {fb}", lambda: self._mode_is(fb), self.cfg.mode_timeout_s)
            confirmed = True
            self.log(f"{canonical_mode(self.flavour, fb)} confirmed: the autopilot is in control")
            self._event("mode", f"fallback {fb} confirmed")
        except (BridgeError, LinkError, OSError) as exc:
            self.log(f"could not confirm {fb}: {exc}; the autopilot's own offboard-loss failsafe applies")
            self._event("failsafe", f"fallback {fb} not confirmed: {exc}")
        self._fallback = (fb, confirmed)
        return d

    def _result(self, outcome: Decision, stats) -> FlightResult:
        rows = self._rows
        n = len(rows)

        def col(i, width):
            return np.array([r[i] for r in rows], dtype=float).reshape(n, width) if n else np.zeros((0, width))

        completed = outcome is not None and outcome.action is Action.COMPLETE
        action = outcome.action.value if outcome else "aborted"
        return FlightResult(
            flavour=self.flavour, completed=completed, failsafe=None if completed else (outcome.reason if outcome else None),
            action=action, fallback_mode=self._fallback[0], fallback_confirmed=self._fallback[1],
            loop=stats.summary() if stats else {}, t_s=col(0, 1).ravel(), x=col(1, 12), ref_pos_ned_m=col(2, 3),
            ref_yaw_rad=col(3, 1).ravel(), u_rad=col(4, 4), u_sat=col(5, 4).astype(bool), d_hat=col(6, 6),
            d_true=col(7, 6), handback_wall_s=self.handback_wall_s, last_setpoint_wall_s=self.last_setpoint_wall_s,
            t0_tel_s=self._t0_tel, mission=self._mission, events=list(self.events),
        )
