"""One flight: start-up (``startup``), the loop (link -> estimate -> law -> safety -> output -> link),
the hand-back, and the flight record.

Hand-back: stop streaming at once (servo-level output: the Lua script's timeout hands the servos back); on a failsafe or at mission end request
the fallback mode chosen at start-up and confirm it; if the pilot or the autopilot changed the mode, or
the vehicle was disarmed, only stop. With the virtual RC the bridge stays the pilot's sticks until the
vehicle is disarmed (LAND ends disarmed on the ground), then releases them. An abort after the bridge
armed: disarm if on the ground, else the fallback. Every step goes to the log and the record.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from heliflight.control.registry import make_controller
from heliflight.bridge import setup, startup
from heliflight.bridge.actuator_check import ActuatorOps, verify_actuator_path
from heliflight.bridge.estimate import Estimator
from heliflight.bridge.link import Link, LinkError, canonical_mode, enable_signing, mavlink
from heliflight.bridge.loop import LockstepScheduler, TelemetryDrivenScheduler
from heliflight.bridge.missions import MissionError, envelope_problems, extent, make_mission
from heliflight.bridge.output import Output
from heliflight.bridge.core import FlightCore, Tick
from heliflight.bridge.safety import Action, Cause, Decision, Envelope, FailsafeMonitor, State
from heliflight.bridge.session import BridgeError, LinkLost, Session
from heliflight.bridge.signals import Interrupted, signals_held
from heliflight.realtime import collect_if_due, collector_in_slack, freeze_startup_objects
from heliflight.record_fields import CYCLE_FIELDS


class RowBlocks:
    """The FlightResult's per-cycle arrays: each record row and the 12-state x (estimate or truth), in
    float64 blocks of ``BLOCK`` rows, so a long flight's arrays are never copied while it flies."""

    BLOCK = 4096

    def __init__(self) -> None:
        self._blocks: list[np.ndarray] = []
        self._n = 0
        self._w = len(CYCLE_FIELDS)

    def append(self, row: list[float], x_parts: tuple) -> None:
        k = self._n % self.BLOCK
        if k == 0:
            self._blocks.append(np.empty((self.BLOCK, self._w + 12)))
        b = self._blocks[-1][k]
        b[:self._w] = row
        b[self._w:] = np.concatenate(x_parts)
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def array(self) -> np.ndarray:
        if not self._blocks:
            return np.zeros((0, self._w + 12))
        return np.concatenate(self._blocks)[:self._n]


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
    fallback_mode: str = "auto"  # auto | LOITER | LAND | HOLD (PX4); auto: LOITER only with a live pilot
    virtual_rc: bool = False  # the bridge plays the pilot's transmitter (interlock, centred sticks)
    confirm_virtual_rc: bool = False  # allow the virtual RC on an autopilot that does not say it is a simulator
    telemetry_timeout_s: float = 0.1
    heartbeat_timeout_s: float = 1.5
    telemetry_rate_hz: float | None = None  # default: twice the loop rate, at most 400 Hz
    connect_timeout_s: float = 10.0
    step_timeout_s: float = 5.0
    mode_timeout_s: float = 3.0
    takeoff_timeout_s: float = 60.0
    estimate_timeout_s: float = 120.0  # EKF / GPS / home after boot (the firmware needs ~40 s)
    pilot_timeout_s: float = 60.0  # a pilot asked to move the interlock switch
    land_timeout_s: float = 120.0  # after hand-back with the virtual RC: until disarmed
    lockstep_timeout_s: float = 1.0
    px4_prestream_s: float = 1.2
    rate_check_s: float = 1.0
    source: str = "hardware"
    slew_full_travel_s: float = 0.2  # actuator slew limit: full travel in this time (servo speed class)
    input_delay_s: float = 0.0  # telemetry latency + actuator delay: observers pair inputs with measurements
    loop_poll_s: float = 0.0  # real time: poll, not sleep, from this long before the sample due next
    signing_key: bytes | None = None  # MAVLink 2 signing (32-byte secret): sign all, accept only signed
    tlog_path: str | None = None  # the autopilot's messages as received (replayable: heliflight.bridge.replay)
    result_arrays: bool = True  # FlightResult per-cycle arrays (0.6 KB a cycle in memory; fly: off, the record has them)


@dataclass
class FlightResult:
    flavour: str
    completed: bool
    failsafe: str | None  # reason of a failsafe / stop, None if the mission completed
    action: str  # "mission complete" | "failsafe" | "stop"
    cause: Cause | None  # why the flight ended (None: aborted before the loop)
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
    """The loop's take-over handshake between ticks (the core holds the flight's own state)."""

    target_mode: str
    prestream_s: float
    t_stream0: float
    mode_requested_at: float | None = None
    overruns_seen: int = 0


class Bridge:
    """One flight: ``run()`` does start-up, the mission and the hand-back; returns a FlightResult."""

    def __init__(self, profile, cfg: BridgeConfig, log: Callable[[str], None] = print, truth: TruthFn | None = None,
                 clock: Callable[[], float] = time.monotonic, source=None):
        """``source``: a message source instead of ``cfg.connect`` (a ``replay.ReplaySource``: then its
        virtual clock is the bridge's)."""
        if source is not None:
            clock = source.clock
        self.profile, self.cfg, self._log, self.truth, self.clock = profile, cfg, log, truth, clock
        self._source = source
        self.envelope = Envelope.from_profile(profile)
        self.estimator = Estimator()
        self.monitor = FailsafeMonitor(cfg.telemetry_timeout_s, cfg.heartbeat_timeout_s)
        self.s: Session | None = None
        self.state = startup.StartupState()
        self.last_setpoint_wall_s = math.nan
        self.handback_wall_s = math.nan
        self._rec = None
        self._t0_tel = math.nan
        self._rows = RowBlocks()
        self._t_commanding = False
        self._output: Output | None = None
        self._fallback: tuple[str | None, bool | None] = (None, None)
        self._mission = None
        self._extent = None  # the checked mission's reach (missions.Extent)
        self._ctrl = None
        self._core: FlightCore | None = None

    @property
    def link(self) -> Link:
        return self.s.link

    @property
    def flavour(self) -> str:
        return self.s.flavour if self.s else "unknown"

    @property
    def events(self) -> list:
        return self.s.events if self.s else []

    def log(self, msg: str) -> None:
        self.s.log(msg)

    def _telemetry_rate_hz(self) -> float:
        """Telemetry at twice the loop rate halves the mean sample age at a tick (phase margin of
        the law's inner attitude loop); lockstep needs only the step markers."""
        cfg = self.cfg
        if cfg.telemetry_rate_hz:
            return cfg.telemetry_rate_hz
        return cfg.rate_hz if cfg.lockstep else min(2.0 * cfg.rate_hz, 400.0)

    # -- flight ------------------------------------------------------------------------------

    def _open_record(self, mission_name: str, duration_s: float) -> None:
        if not self.cfg.record_path:
            return
        from heliflight.recorder import RecordWriter

        fields = list(CYCLE_FIELDS)
        meta = {
            "controller": self.cfg.controller if self.cfg.output != "position" else "autopilot-position",
            "airframe": self.profile.name, "mission": mission_name, "source": self.cfg.source,
            "u_min_rad": list(map(float, self.profile.u_min_rad)), "u_max_rad": list(map(float, self.profile.u_max_rad)),
            "segments": [{"name": mission_name, "t_start_s": 0.0, "t_end_s": duration_s}],
            "output": self.cfg.output, "flavour": self.flavour, "rate_hz": self.cfg.rate_hz, "lockstep": self.cfg.lockstep,
        }
        self._rec = RecordWriter(self.cfg.record_path, fields, meta)
        for t, kind, message, data in self.events:
            self._write_event(t, kind, message, data)
        self.s.on_event = self._write_event

    def _write_event(self, t_tel_s: float, kind: str, message: str, data: dict) -> None:
        """An event into the record, stamped in mission time (0 before take-over)."""
        t = t_tel_s - self._t0_tel
        self._rec.write_event(t if math.isfinite(t) else 0.0, kind, message, **data)

    def run(self) -> FlightResult:
        cfg = self.cfg
        # built before the link opens: a compiled law's first construction takes a moment, which must
        # not pause our heartbeat, the virtual RC or the setpoint stream later
        self._ctrl = make_controller(cfg.controller, self.profile) if cfg.output != "position" else None
        try:
            link = Link(cfg.connect, cfg.baud, clock=self.clock, source=self._source, tlog_path=cfg.tlog_path)
            if cfg.signing_key is not None:
                enable_signing(link, cfg.signing_key)
        except LinkError as exc:
            raise BridgeError(str(exc)) from None
        self.s = Session(link, self.estimator, self._log, self.clock, cfg.lockstep)
        outcome: Decision | None = None
        stats = None
        try:
            g = float(self.profile.physics.get("gravity_m_s2", 9.81))
            channels = dict(self.profile.actuators.channels) if cfg.output == "actuators" else None
            startup.run(self.s, cfg, self.envelope, g, self._telemetry_rate_hz(), self.state, self.profile.name, channels,
                        law=self._ctrl)
            outcome, stats = self._fly()
        except (KeyboardInterrupt, Interrupted) as exc:
            name = exc.name if isinstance(exc, Interrupted) else "SIGINT"
            outcome = Decision(Action.FAILSAFE, f"interrupted by {name}" + (" (Ctrl-C)" if name == "SIGINT" else ""),
                               Cause.SIGNAL)
            with signals_held():  # a second signal must not cut the hand-back short
                self.log(f"{name}: handing back")
                self.s.event("failsafe", outcome.reason, signal=name)
                self._abort(outcome)
            raise
        except BridgeError as exc:
            self.log(f"aborted: {exc}")
            self.s.event("failsafe" if self.monitor.state is State.ACTIVE else "info", f"aborted: {exc}")
            self._abort(Decision(Action.FAILSAFE, str(exc), Cause.ABORTED))
            raise
        except Exception as exc:
            outcome = Decision(Action.FAILSAFE, f"bridge crashed: {type(exc).__name__}: {exc}", Cause.CRASHED)
            self._abort(outcome)
            raise
        finally:
            self._release_virtual_rc()
            if self._rec is None and cfg.record_path and self.events:
                self._open_record(cfg.mission, 0.0)
            if self._rec is not None:
                self.s.on_event = None
                self._rec.close()
            link.close()
        return self._result(outcome, stats)

    def _abort(self, d: Decision) -> None:
        """Leave the vehicle as a pilot would accept it: after take-over the fallback; before it, if the
        bridge armed the vehicle, disarm it on the ground or hand back in the fallback in the air."""
        if d.cause is not None and d.cause.link_dead:
            return
        try:
            if self._t_commanding:  # streaming started: stop it; request the fallback only if we had control
                took_over = self.monitor.state is not State.STARTING
                self._handback(d if took_over else Decision(Action.STOP, d.reason, d.cause))
                if took_over:
                    return
            if not (self.state.we_armed and self.s.ap_armed):
                return
            if self.s.on_ground():
                self.log("abort after arming, on the ground: disarming")
                self.s.command("disarm", lambda: self.link.arm(False), mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                               self.cfg.step_timeout_s)
                self.s.wait("the HEARTBEAT to report disarmed", lambda: not self.s.ap_armed, self.cfg.step_timeout_s)
                self.s.event("info", "disarmed on the ground after the abort")
            else:
                self.log("abort after arming, in the air: handing back")
                self._handback(Decision(Action.FAILSAFE, d.reason, d.cause))
        except (BridgeError, LinkError, OSError) as exc:
            self.log(f"could not make the vehicle safe after the abort: {exc}")
            self.s.event("failsafe", f"abort clean-up failed: {exc}")

    def _release_virtual_rc(self) -> None:
        rc = self.s.virtual_rc if self.s else None
        if rc is None:
            return
        self.s.virtual_rc = None
        try:
            self.link.release_rc_override(rc.channels_us())
            self.log("virtual RC released")
        except (OSError, LinkError):
            pass

    def _make_mission(self):
        """The mission from the current position, checked against the envelope (BridgeError if not)."""
        cfg = self.cfg
        est = self.estimator.estimate()
        try:
            mission = make_mission(cfg.mission, est.pos_ned_m, float(est.euler_rad[2]), cfg.duration_s, cfg.yaw,
                                   self.envelope)
        except MissionError as exc:
            raise BridgeError(f"mission: {exc}") from None
        self._extent = extent(mission, float(self.profile.physics.get("gravity_m_s2", 9.81)))
        self._check_extent(mission.name, self._extent)
        return mission

    def _check_extent(self, name: str, ext) -> None:
        problems = envelope_problems(ext, self.envelope)
        if problems:
            raise BridgeError(f"mission '{name}' does not fit the envelope of {self.profile.source_path}: "
                              + "; ".join(problems))

    def _mission_from_here(self):
        """The checked mission moved to the current position; its extent is moved, not sampled again
        (sampling takes 0.7 ms per second of mission here, seconds for a long one: the loop must not wait)."""
        pos = self.estimator.estimate().pos_ned_m
        d = pos - self._mission.trajectory(0.0).pos_ned_m[0]
        self._check_extent(self._mission.name, self._extent.moved(d))
        return self._mission.moved_to(pos)

    def _fly(self):
        """Stream setpoints, take over, fly the mission; returns (Decision, LoopStats) after hand-back."""
        cfg = self.cfg
        s = self.s
        freeze_startup_objects()  # its pause lands before the stream, not in the first cycle
        mission = self._mission = self._make_mission()
        self.log(f"mission {mission.name}: {mission.duration_s:.1f} s from NED "
                 f"{[round(float(v), 2) for v in self.estimator.estimate().pos_ned_m]} m, within the envelope")
        if mission.note:
            self.log(f"mission {mission.name}: {mission.note}")
            self.s.event("info", f"mission {mission.name}: {mission.note}", scale=round(mission.scale, 4))
        output = self._output = Output(cfg.output, self.flavour, self.profile, self.envelope, cfg.slew_full_travel_s)
        ctrl = self._ctrl if output.uses_law else None
        if ctrl is not None and mission.excitation is not None:
            from heliflight.bridge.excitation import ExcitedLaw

            ctrl = ExcitedLaw(ctrl, mission.excitation)
        if ctrl is not None and cfg.input_delay_s > 0 and hasattr(ctrl, "set_measurement_delay"):
            ctrl.set_measurement_delay(cfg.input_delay_s)
        ap = self.state.autopilot
        if cfg.output == "actuators" and not cfg.lockstep:  # (lockstep: our SITL steps only on setpoints)
            ap.check_output_path(self)
        f = _Flight(target_mode=ap.TAKEOVER_MODE, prestream_s=ap.prestream_s(cfg),
                    t_stream0=self.estimator.position_time_s)
        core = self._core = FlightCore(self.monitor, self.envelope, output, ctrl, mission, cfg.rate_hz)
        if cfg.lockstep:
            self._quiet_position_stream()
            sched = LockstepScheduler(cfg.rate_hz, lambda: self.estimator.position_time_s > core.last_t_s,
                                      cfg.lockstep_timeout_s, self.clock)
        else:
            sched = TelemetryDrivenScheduler(cfg.rate_hz, lambda: self.estimator.position_time_s, self.clock,
                                             poll_s=cfg.loop_poll_s)
        core.start_streaming(self.estimator.position_time_s)
        self._t_commanding = True
        self.log(f"streaming {cfg.output} setpoints at {cfg.rate_hz:g} Hz{' (lockstep)' if cfg.lockstep else ''}; "
                 + (f"{f.target_mode} after {f.prestream_s:.1f} s" if f.prestream_s > 0 else f"switching to {f.target_mode}"))
        with collector_in_slack():
            sched.start()
            cpu0 = time.process_time()
            while True:
                try:
                    tick = sched.wait_next(s.pump)
                    if tick is None:
                        d = core.fail(f"lockstep: no telemetry step for {cfg.lockstep_timeout_s:.2f} s",
                                      Cause.LOCKSTEP_TIMEOUT)
                    else:
                        d = self._cycle(f, sched)
                        collect_if_due()  # the setpoint has gone: the collector's pause is off the latency path
                except LinkLost as exc:
                    d = core.fail(str(exc), Cause.LINK_LOST)
                except LinkError as exc:  # a send on a dead link
                    d = core.fail(f"link lost: {exc}", Cause.LINK_LOST)
                if d is not None:
                    break
            sched.stats.cpu_s = time.process_time() - cpu0
        return self._handback(d), sched.stats

    def verify_actuator_path(self) -> None:
        """Before the law takes the servos: the Lua path is live (SERVO_OUTPUT_RAW follows a small offset on
        the tail servo within 2 cycles) and the firmware's mixer takes the servo back after the timeout."""
        s, cfg = self.s, self.cfg
        s.request_streams({"SERVO_OUTPUT_RAW": 200.0}, cfg.step_timeout_s)  # 100 Hz asked gives ~67 Hz
        ops = ActuatorOps(send_pwm=self.link.send_servo_pwm, latest_servo=lambda: s.vehicle.servo, pump=s.pump,
                          clock=self.clock)
        tail = int(self.profile.actuators.channels["tail"])
        timeout_ms = float(s.params.get("HFA_TIMEOUT_MS") or setup.HFA_TIMEOUT_MS)
        try:
            res = verify_actuator_path(ops, channel=tail, rate_hz=cfg.rate_hz, timeout_ms=timeout_ms)
        finally:  # give the link back to the estimate's telemetry
            s.command("SET_MESSAGE_INTERVAL SERVO_OUTPUT_RAW off", lambda: self.link.stop_message("SERVO_OUTPUT_RAW"),
                      mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, cfg.step_timeout_s)
        s.event("info" if res.ok else "failsafe", f"actuator path: {res.reason}", follow_s=res.follow_delay_s,
                release_s=res.release_delay_s)
        if not res.ok:
            raise BridgeError(f"servo-level output refused: the actuator path is not live: {res.reason}")
        self.log(f"actuator path live: {res.reason}")
        s.wait("fresh telemetry after the actuator-path check",
               lambda: self.estimator.age_s(self.clock()) < 0.5 * cfg.telemetry_timeout_s, cfg.step_timeout_s)

    def _cycle(self, f: "_Flight", sched) -> Decision | None:
        """One tick: pump -> handshake -> core step -> send -> record. A Decision ends the flight."""
        s, core = self.s, self._core
        if not core.active:  # its work (the record opened at take-over) is not the setpoint's: read after it
            self._handshake(f, self.estimator.estimate().t_s, self.clock())
        now = self.clock()
        est = self.estimator.estimate()
        tick = Tick(now, est, self.estimator.age_s(now),
                    sched.heartbeat_age_s(now - s.hb_rx_s, est.t_s - s.hb_rx_tel_s),
                    s.mode_is(f.target_mode), s.ap_mode, s.ap_armed, sched.gap_s, sched.force_new,
                    sched.world_waits, s.stream_note(now), self.state.autopilot.flight_estimate_problem(s))
        step = core.step(tick, overrun=sched.stats.overruns > f.overruns_seen)
        f.overruns_seen = sched.stats.overruns
        if step.decision is not None:
            return step.decision
        if step.setpoint is None:  # a HOLD before the first setpoint: nothing to repeat
            return None
        truth = self.truth() if (self.truth is not None and core.active and not step.held) else None  # before the SITL steps on
        late = core.late(tick, self.clock())
        if late is not None:
            return late
        step.setpoint.send(self.link, int(round(est.t_s * 1e3)))
        self.last_setpoint_wall_s = self.clock()
        if step.held:
            return None
        latency = self.last_setpoint_wall_s - self.estimator.rx_time_s()
        sched.stats.latencies.add(latency)
        row = core.finish(step, latency, self.estimator.age_s(now), truth)  # what the setpoint does not need: after it
        if row is not None:
            self._keep_row(step, row, truth)
        return core.is_complete(step)

    def _handshake(self, f: "_Flight", t_tel: float, now: float) -> None:
        """Request the take-over mode after the adapter's pre-stream; take over when the HEARTBEAT confirms."""
        cfg = self.cfg
        if f.mode_requested_at is None:
            if t_tel - f.t_stream0 >= f.prestream_s:
                self.log(f"requesting mode {f.target_mode}")
                self.s.request_mode(f.target_mode)
                f.mode_requested_at = now
        elif self.s.mode_is(f.target_mode):
            mission = self._mission = self._mission_from_here()  # from the take-over position
            self._t0_tel = t_tel
            self._core.take_over(mission, t_tel)
            self._open_record(mission.name, mission.duration_s)
            self.log(f"{f.target_mode} confirmed: flying {mission.name} "
                     f"({cfg.controller if self._core.ctrl else 'autopilot position controller'})")
            self.s.event("info", f"take-over in {f.target_mode}", t_tel_s=t_tel)
        elif now - f.mode_requested_at > cfg.mode_timeout_s:
            raise BridgeError(f"autopilot did not switch to {f.target_mode} within {cfg.mode_timeout_s:.1f} s "
                              f"(still {self.s.ap_mode}); ack {self.s.acks.get(mavlink.MAV_CMD_DO_SET_MODE)}")

    def _quiet_position_stream(self) -> None:
        """Lockstep: stop the free-run LOCAL_POSITION_NED stream so only step markers remain.

        Otherwise free-run samples still in flight when streaming starts would each answer with
        an extra setpoint, and the loop would run one SITL step behind for the whole flight.
        """
        self.s.command("SET_MESSAGE_INTERVAL LOCAL_POSITION_NED off", lambda: self.link.stop_message("LOCAL_POSITION_NED"),
                      mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, self.cfg.step_timeout_s)
        seen = {"t": self.estimator.position_time_s, "rx": self.clock()}

        def quiet() -> bool:
            if self.estimator.position_time_s != seen["t"]:
                seen["t"], seen["rx"] = self.estimator.position_time_s, self.clock()
            return self.clock() - seen["rx"] > 0.05

        self.s.wait("the free-run position stream to stop", quiet, self.cfg.step_timeout_s)

    def _keep_row(self, step, row: list[float], truth) -> None:
        """The row into the record, and into the FlightResult's arrays (the truth's full state when given)."""
        est = step.est
        x = (est.pos_ned_m, est.vel_ned_m_s, est.euler_rad, est.rates_frd_rad_s) if truth is None else (truth[0],)
        if self.cfg.result_arrays:
            self._rows.append(row, x)
        if self._rec is not None:
            self._rec.write_cycle(row)

    # -- hand-back ---------------------------------------------------------------------------

    def _handback(self, d: Decision) -> Decision:
        """Stop streaming (already: no setpoint is sent after this), release the actuator path, fall back."""
        s = self.s
        self.handback_wall_s = self.clock()
        self._t_commanding = False
        try:
            if self._output is not None:
                self._output.release(self.link)
            if self.cfg.lockstep:  # give the free-run position stream back
                self.link.request_message_interval("LOCAL_POSITION_NED", self._telemetry_rate_hz())
        except (OSError, LinkError) as exc:  # a dead link: nothing more to send; the autopilot's own failsafe applies
            self.log(f"link error during hand-back: {exc}")
        reason = d.reason
        if d.cause is not None and d.cause.link_dead:
            self.log(f"FAILSAFE: {reason}; nothing can be sent: the autopilot's own failsafes apply")
            s.event("failsafe", reason, action="link lost")
            self._fallback = (None, None)
            return d
        if d.action is Action.STOP:
            self.log(f"hand-back: {reason}")
            s.event("failsafe", reason, action="stop", mode=s.ap_mode)
            self._fallback = (None, None)
            self._hold_virtual_rc_until_disarmed("another pilot or GCS has the vehicle in " + s.ap_mode)
            return d
        fb = self.state.fallback_mode or self.cfg.fallback_mode
        if d.cause is Cause.ESTIMATE_DEGRADED and fb != "LAND":  # LOITER / HOLD hold a position it no longer has
            self.log(f"no usable position: LAND instead of {fb}")
            fb = "LAND"
        if d.action is Action.COMPLETE:
            self.log(f"mission complete: handing back in {fb}")
            s.event("info", "mission complete", fallback=fb)
        else:
            t_m = self.estimator.position_time_s - self._t0_tel
            self.log(f"FAILSAFE{f' at t = {t_m:.2f} s' if math.isfinite(t_m) else ''}: {reason}; requesting {fb}")
            s.event("failsafe", reason, action="failsafe", fallback=fb)
        confirmed = False
        try:
            ours = self.state.autopilot.TAKEOVER_MODE if self.state.autopilot else fb
            if s.hand_mode(fb, ours, self.cfg.mode_timeout_s):
                confirmed = True
                self.log(f"{canonical_mode(self.flavour, fb)} confirmed: the autopilot is in control")
                s.event("mode", f"fallback {fb} confirmed")
            else:
                self.log(f"the autopilot is in {s.ap_mode} (the pilot's or its own failsafe's choice): {fb} not "
                         f"requested again")
                s.event("mode", f"fallback {fb} overtaken by {s.ap_mode}")
        except (BridgeError, LinkError, OSError) as exc:
            self.log(f"could not confirm {fb}: {exc}; the autopilot's own offboard-loss failsafe applies")
            s.event("failsafe", f"fallback {fb} not confirmed: {exc}")
        self._fallback = (fb, confirmed)
        if confirmed:
            self._hold_virtual_rc_until_disarmed(f"{fb} is in control")
        return d

    def _hold_virtual_rc_until_disarmed(self, why: str) -> None:
        """With the virtual RC, stay the pilot's sticks (interlock on, collective centred) while armed."""
        s = self.s
        if s.virtual_rc is None or not s.ap_armed:
            return
        limit = self.cfg.land_timeout_s
        self.log(f"{why}: the virtual RC holds the interlock on and the sticks centred until the vehicle is "
                 f"disarmed (at most {limit:.0f} s)")
        try:
            s.wait("the vehicle to land and disarm", lambda: not s.ap_armed, limit,
                   lambda: f"mode {s.ap_mode}, height {s.height_above_home_m():.1f} m")
            self.log("vehicle disarmed")
            s.event("info", "disarmed after hand-back")
        except BridgeError as exc:
            self.log(f"{exc}: releasing the virtual RC with the vehicle still armed")
            s.event("failsafe", f"virtual RC released while armed: {exc}")

    def _result(self, outcome: Decision, stats) -> FlightResult:
        rows = self._rows.array()

        def col(first: str, width: int) -> np.ndarray:
            i = CYCLE_FIELDS.index(first)
            return rows[:, i:i + width]

        completed = outcome is not None and outcome.action is Action.COMPLETE
        action = outcome.action.value if outcome else "aborted"
        return FlightResult(
            flavour=self.flavour, completed=completed, failsafe=None if completed else (outcome.reason if outcome else None),
            action=action, cause=outcome.cause if outcome else None, fallback_mode=self._fallback[0], fallback_confirmed=self._fallback[1],
            loop=stats.summary() if stats else {}, t_s=col("t_s", 1).ravel(), x=rows[:, len(CYCLE_FIELDS):],
            ref_pos_ned_m=col("ref.pos_ned_m.x", 3), ref_yaw_rad=col("ref.yaw_rad", 1).ravel(),
            u_rad=col("cmd.u_rad.col", 4), u_sat=col("cmd.sat.col", 4).astype(bool), d_hat=col("obs.d_hat.d1", 6),
            d_true=col("truth.d.d1", 6), handback_wall_s=self.handback_wall_s, last_setpoint_wall_s=self.last_setpoint_wall_s,
            t0_tel_s=self._t0_tel, mission=self._mission, events=list(self.events),
        )
