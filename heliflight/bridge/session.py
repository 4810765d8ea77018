"""The bridge's conversation with one autopilot: receive and dispatch, our heartbeat, the virtual RC,
commands with their acks and the autopilot's own words, parameters, events for the flight record.

Everything the start-up, the loop and the hand-back send or wait for goes through ``Session.pump``,
so our heartbeat and the virtual RC keep flowing whatever the bridge is waiting for.
"""
from __future__ import annotations

import math
from typing import Callable

from heliflight.bridge.estimate import Estimator
from heliflight.bridge.link import (
    Attitude, AttitudeQuaternion, CommandAck, Heartbeat, LocalPosition, Link, LinkError, OUR_COMPID, OUR_SYSID,
    ParamValue, StatusText, canonical_mode, float_of_param, mavlink,
)
from heliflight.bridge.vehicle import LANDED_ON_GROUND, VehicleStatus
from heliflight.bridge.virtual_rc import VirtualRC

MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                    5: "IN_PROGRESS", 6: "CANCELLED"}
REASON_WAIT_S = 0.5  # STATUSTEXT reasons follow a refusal's COMMAND_ACK within this time
STREAM_ASK_AGAIN_S = 0.25  # a kept stream that fell behind is asked again at most this often
_TELEMETRY_NAMES = {Attitude: "ATTITUDE", AttitudeQuaternion: "ATTITUDE_QUATERNION", LocalPosition: "LOCAL_POSITION_NED"}


class BridgeError(RuntimeError):
    """Start-up aborted (or the bridge refused to fly); the message says which step and why."""


class LinkLost(BridgeError):
    """The connection to the autopilot is gone (closed by the peer, or unusable)."""


class Session:
    """One autopilot on one link, as the bridge sees it."""

    def __init__(self, link: Link, estimator: Estimator, log: Callable[[str], None], clock: Callable[[], float],
                 lockstep: bool = False):
        self.link, self.estimator, self._log, self.clock, self.lockstep = link, estimator, log, clock, lockstep
        self.vehicle = VehicleStatus()
        self.flavour = "unknown"
        self.ap_mode = ""
        self.ap_armed = False
        self.hb_rx_s = -math.inf
        self.hb_rx_tel_s = -math.inf
        self._hb_tx_tel_s = -math.inf
        self.acks: dict[int, int] = {}
        self.params: dict[str, float] = {}
        self.counts: dict[str, list] = {}  # telemetry stamps by message type, only of the types a rate check put here
        self.events: list[tuple] = []  # (tel time or nan, kind, message, data)
        self.on_event: Callable[[float, str, str, dict], None] | None = None  # the open record, if any
        self.virtual_rc: VirtualRC | None = None
        self.disarmed_in_flight = False
        self._rejections_logged = 0
        self.kept_streams_hz: dict[str, float] = {}
        self.streams_asked_again = 0
        self._tel_rx_s: dict[str, float] = {}
        self._at_rate: set[str] = set()
        self._fell_behind: tuple[float, list[str]] | None = None
        self._streams_asked_s = -math.inf
        self._streams_checked_s = -math.inf

    # -- log and events ------------------------------------------------------------------------

    def log(self, msg: str) -> None:
        self._log(f"[bridge] {msg}")

    def event(self, kind: str, message: str, **data) -> None:
        t = self.estimator.position_time_s
        self.events.append((t, kind, message, data))
        if self.on_event is not None:
            self.on_event(t, kind, message, data)

    # -- receive and dispatch ------------------------------------------------------------------

    def pump(self, timeout_s: float) -> bool:
        """Receive and dispatch one message (waiting up to timeout_s); send what is due (heartbeat, RC).
        True if a message came.

        Raises LinkLost when the link is gone.
        """
        try:
            msg = self.link.recv(max(0.0, timeout_s))
            now = self.clock()
            t_tel = self.estimator.position_time_s
            if self.link.heartbeat_due() or (self.lockstep and t_tel - self._hb_tx_tel_s >= 1.0):
                self.link.send_heartbeat()
                self._hb_tx_tel_s = t_tel
            if self.virtual_rc is not None and self.virtual_rc.due(now):
                self.link.send_rc_override(self.virtual_rc.channels_us())
                self.virtual_rc.sent(now)
        except LinkError as exc:
            raise LinkLost(f"link lost: {exc}") from None
        if msg is not None:
            self._dispatch(msg, now)
        elif self.kept_streams_hz and now - self._streams_checked_s >= 0.005:  # all read: a gap is the link's
            self._streams_checked_s = now
            try:
                self._keep_streams(now)
            except LinkError as exc:
                raise LinkLost(f"link lost: {exc}") from None
        return msg is not None

    def _dispatch(self, msg, now: float) -> None:
        if isinstance(msg, (Attitude, AttitudeQuaternion, LocalPosition)):
            self._on_telemetry(msg, now)
        elif isinstance(msg, Heartbeat):
            self._on_heartbeat(msg, now)
        elif isinstance(msg, CommandAck):
            self.acks[msg.command] = msg.result
        elif isinstance(msg, ParamValue):  # PX4 sends integers byte-wise (PARAM_ENCODE_BYTEWISE), ArduPilot C-cast
            self.params[msg.name] = float_of_param(msg.value, msg.param_type, bytewise=self.flavour == "px4")
        elif self.vehicle.on_message(msg, now) and isinstance(msg, StatusText):
            self.log(f"autopilot says: {msg.text}")
            self.event("statustext", msg.text, severity=msg.severity)

    def keep_streams(self, rates_hz: dict[str, float]) -> None:
        """Keep these telemetry streams at their rates (free run only): one that falls behind (no
        sample for 3 intervals, 20 ms at least, once it has reached its rate) is asked again, at most every
        STREAM_ASK_AGAIN_S. Another ground station on the link resets them: ArduPilot's
        REQUEST_DATA_STREAM re-initialises every message interval of the stream
        (GCS_Param.cpp handle_request_data_stream), which MAVProxy sends every 15 s at --streamrate
        (default 4 Hz)."""
        if not self.lockstep:
            self.kept_streams_hz.update(rates_hz)

    def _keep_streams(self, now: float) -> None:
        if now - self._streams_asked_s < STREAM_ASK_AGAIN_S:
            return
        late = [(n, hz, now - self._tel_rx_s[n]) for n, hz in self.kept_streams_hz.items()
                if n in self._at_rate and now - self._tel_rx_s[n] > max(3.0 / hz, 0.02)]
        if not late:
            return
        self._streams_asked_s = now
        for name, hz, _ in late:
            self.link.request_message_interval(name, hz)  # its COMMAND_ACK is taken by pump as any other
        self.streams_asked_again += 1
        self._fell_behind = (now, [n for n, _, _ in late])
        what = ", ".join(f"{n} (no sample for {gap * 1e3:.0f} ms, asked {hz:g} Hz)" for n, hz, gap in late)
        msg = f"telemetry fell behind: {what}; asked again"
        self.event("warning", msg, streams=[n for n, _, _ in late])
        if self.streams_asked_again <= 3 or self.streams_asked_again % 20 == 0:
            self.log(f"{msg} (another ground station on this link may reset stream rates with REQUEST_DATA_STREAM, "
                     f"e.g. MAVProxy every 15 s: start it with --streamrate -1)")

    def stream_note(self, now: float, within_s: float = 1.0) -> str | None:
        """Why telemetry may be stale: kept streams fell behind within ``within_s`` (None if not)."""
        if self._fell_behind is None or now - self._fell_behind[0] > within_s:
            return None
        return (f"{' and '.join(self._fell_behind[1])} fell behind and were asked again: another ground station "
                f"on this link may reset the stream rates (REQUEST_DATA_STREAM; MAVProxy: --streamrate -1)")

    def _on_telemetry(self, msg, now: float) -> None:
        name = _TELEMETRY_NAMES[type(msg)]
        hz = self.kept_streams_hz.get(name)
        if hz is not None and name not in self._at_rate and now - self._tel_rx_s.get(name, -math.inf) < 2.0 / hz:
            self._at_rate.add(name)  # kept from its first samples at the asked rate on
        self._tel_rx_s[name] = now
        est = self.estimator
        why = {Attitude: est.on_attitude, AttitudeQuaternion: est.on_attitude_quaternion,
               LocalPosition: est.on_local_position}[type(msg)](msg, now)
        stamps = self.counts.get(type(msg).__name__)
        if stamps is not None:
            stamps.append(msg.time_boot_ms * 1e-3)
        if why and (self._rejections_logged < 5 or est.rejected % 100 == 0):
            self._rejections_logged += 1
            self.log(f"telemetry rejected: {why}")
            self.event("info", f"telemetry rejected: {why}")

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
            self.event("mode", hb.mode, previous=self.ap_mode)
            self.ap_mode = hb.mode
        if hb.armed != self.ap_armed:
            self.ap_armed = hb.armed
            self.log("autopilot armed" if hb.armed else "autopilot disarmed")
            self.event("arm" if hb.armed else "disarm", "armed" if hb.armed else "disarmed")

    # -- waiting, commands, parameters, modes ----------------------------------------------------

    def wait(self, what: str, done: Callable[[], bool], timeout_s: float,
             progress: Callable[[], str] | None = None, progress_every_s: float = 5.0) -> None:
        """Pump until ``done()``; BridgeError after ``timeout_s``. ``progress()`` is logged every few seconds."""
        start = self.clock()
        deadline = start + timeout_s
        next_progress = start + progress_every_s
        while not done():
            now = self.clock()
            if now >= deadline:
                tail = f" ({progress()})" if progress else ""
                raise BridgeError(f"timed out after {timeout_s:.1f} s waiting for {what}{tail}")
            if progress is not None and now >= next_progress:
                self.log(f"still waiting for {what}: {progress()} ({now - start:.0f} s)")
                next_progress = now + progress_every_s
            self.pump(min(0.05, deadline - now))

    def command(self, what: str, send: Callable[[], None], command_id: int, timeout_s: float) -> None:
        """Send a COMMAND_LONG and wait for its COMMAND_ACK; BridgeError with the autopilot's words unless accepted."""
        self.acks.pop(command_id, None)
        sent_s = self.clock()
        send()
        self.wait(f"COMMAND_ACK of {what}", lambda: command_id in self.acks, timeout_s)
        result = self.acks[command_id]
        if result == mavlink.MAV_RESULT_ACCEPTED:
            return
        until = self.clock() + REASON_WAIT_S
        self.wait("the reason", lambda: self.clock() >= until, REASON_WAIT_S + 1.0)
        words = self.vehicle.texts_since(sent_s)
        reason = "; ".join(words) if words else "the autopilot gave no reason"
        raise BridgeError(f"autopilot refused {what}: {reason} (MAV_RESULT_{MAV_RESULT_NAMES.get(result, result)})")

    def read_params(self, names: list[str], timeout_s: float) -> dict[str, float | None]:
        """PARAM_REQUEST_READ each name (one retry for the missing); None for those never answered."""
        pending = [n for n in names if n not in self.params]
        for attempt in range(2):
            for n in pending:
                self.link.request_param(n)
            try:
                self.wait("parameters", lambda: all(n in self.params for n in pending), timeout_s / 2)
            except BridgeError:
                pass
            pending = [n for n in pending if n not in self.params]
            if not pending:
                break
        return {n: self.params.get(n) for n in names}

    def request_mode(self, name: str) -> None:
        self.acks.pop(mavlink.MAV_CMD_DO_SET_MODE, None)
        self.link.set_mode(self.flavour, name)

    def mode_is(self, name: str) -> bool:
        return self.ap_mode == canonical_mode(self.flavour, name)

    def switch_mode(self, name: str, timeout_s: float) -> None:
        if self.mode_is(name):
            return
        self.log(f"requesting mode {name}")
        sent_s = self.clock()
        self.request_mode(name)

        def progress() -> str:
            ack = self.acks.get(mavlink.MAV_CMD_DO_SET_MODE)
            words = "; ".join(self.vehicle.texts_since(sent_s))
            return f"now {self.ap_mode}" + (f", ack MAV_RESULT_{MAV_RESULT_NAMES.get(ack, ack)}" if ack else "") + \
                (f", autopilot says: {words}" if words else "")

        self.wait(f"the HEARTBEAT to confirm mode {name}", lambda: self.mode_is(name), timeout_s, progress)

    def hand_mode(self, name: str, ours: str, timeout_s: float, resend_s: float = 0.5) -> bool:
        """Request mode ``name`` and wait for the HEARTBEAT to confirm it, requesting again every
        ``resend_s`` while the autopilot is still in our mode ``ours`` (a request lost on a lossy or
        black-holed link). True when confirmed; False as soon as another mode than ours or ``name`` is
        reported (a pilot's or the autopilot's own failsafe: accepted, never overridden). BridgeError
        after ``timeout_s``."""
        self.request_mode(name)
        last = self.clock()

        def settled() -> bool:
            nonlocal last
            if self.mode_is(name) or not self.mode_is(ours):
                return True
            if self.clock() - last >= resend_s:
                self.request_mode(name)
                last = self.clock()
            return False

        self.wait(f"the HEARTBEAT to confirm {name}", settled, timeout_s)
        return self.mode_is(name)

    def request_streams(self, rates_hz: dict[str, float], timeout_s: float, optional: bool = False) -> None:
        """SET_MESSAGE_INTERVAL for each; ``optional``: a refusal is logged, not an error."""
        for name, hz in rates_hz.items():
            try:
                self.command(f"SET_MESSAGE_INTERVAL {name} {hz:g} Hz",
                             lambda n=name, r=hz: self.link.request_message_interval(n, r),
                             mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, timeout_s)
            except BridgeError as exc:
                if not optional or isinstance(exc, LinkLost):
                    raise
                self.log(f"{exc}: going on without it")

    # -- vehicle state -------------------------------------------------------------------------

    def height_above_home_m(self) -> float:
        est = self.estimator.estimate()
        if est is None:
            return math.nan
        home_z = self.vehicle.home.pos_ned_m[2] if self.vehicle.home is not None else 0.0
        return float(home_z - est.pos_ned_m[2])

    def on_ground(self) -> bool:
        """Landed (EXTENDED_SYS_STATE), or, without it, within 0.5 m of home height and not climbing."""
        if self.vehicle.landed_state:
            return self.vehicle.landed_state == LANDED_ON_GROUND
        est = self.estimator.estimate()
        return est is not None and abs(self.height_above_home_m()) < 0.5 and abs(float(est.vel_ned_m_s[2])) < 0.3
