"""Safety layer: envelope, staleness, non-finite checks, saturation/slew limits, failsafe state machine.

Pure: every function returns a decision and does no I/O; the bridge acts on it. Failsafe policy:
any trigger stops our setpoint stream at once; the bridge then requests the fallback mode chosen at
start-up and confirms it. If the pilot or the autopilot left our mode, we only stop (the pilot's
choice wins, nothing is requested). A dead link: nothing can be sent, the autopilot's own failsafe
applies. Every decision carries a ``Cause`` (what the bridge acts on) and its text (what it says).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from heliflight.types import StateEstimate

DEFAULT_TELEMETRY_TIMEOUT_S = 0.1
DEFAULT_HEARTBEAT_TIMEOUT_S = 1.5
DEFAULT_ENVELOPE_PERSIST_S = 0.1  # an envelope excursion must last this long (one noisy sample is not a trip)
# a degraded estimate (EKF flags at 2 Hz, GPS fix at 1 Hz) must be reported this long: one report more
DEFAULT_ESTIMATE_PERSIST_S = 1.0


@dataclass(frozen=True)
class Envelope:
    """Flight envelope of a profile's ``envelope`` section (altitude = height above home, up positive)."""

    max_tilt_rad: float = 0.6
    max_rate_rad_s: float = 3.0
    max_speed_m_s: float = 8.0
    north_m: tuple[float, float] = (-100.0, 100.0)
    east_m: tuple[float, float] = (-100.0, 100.0)
    altitude_m: tuple[float, float] = (-1.0, 50.0)

    @classmethod
    def from_profile(cls, profile) -> "Envelope":
        e = profile.envelope
        if e is None:
            return cls()
        return cls(e.max_tilt_rad, e.max_rate_rad_s, e.max_speed_m_s, tuple(e.geofence_north_m),
                   tuple(e.geofence_east_m), tuple(e.altitude_m))

    def violation(self, est: StateEstimate) -> str | None:
        """Reason the state is outside the envelope, or None (scalar maths: it runs every cycle)."""
        n, e, d = (float(v) for v in est.pos_ned_m)
        roll, pitch = float(est.euler_rad[0]), float(est.euler_rad[1])
        tilt = math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch))))
        if not tilt <= self.max_tilt_rad:  # (NaN fails every check)
            return f"tilt {tilt:.2f} rad > max_tilt_rad {self.max_tilt_rad:.2f}"
        rates = [abs(float(v)) for v in est.rates_frd_rad_s]
        i = max(range(3), key=rates.__getitem__)
        if not rates[i] <= self.max_rate_rad_s:
            return f"body rate {'pqr'[i]} {rates[i]:.2f} rad/s > max_rate_rad_s {self.max_rate_rad_s:.2f}"
        speed = math.sqrt(sum(float(v) * float(v) for v in est.vel_ned_m_s))
        if not speed <= self.max_speed_m_s:
            return f"speed {speed:.1f} m/s > max_speed_m_s {self.max_speed_m_s:.1f}"
        if not (self.north_m[0] <= n <= self.north_m[1] and self.east_m[0] <= e <= self.east_m[1]):
            box = " x ".join(f"[{float(lo):g}, {float(hi):g}]" for lo, hi in (self.north_m, self.east_m))
            return f"outside geofence: north {n:.1f} m, east {e:.1f} m (box {box} m)"
        if not self.altitude_m[0] <= -d <= self.altitude_m[1]:
            return f"altitude {-d:.1f} m outside [{float(self.altitude_m[0]):g}, {float(self.altitude_m[1]):g}] m"
        return None


@dataclass
class OutputLimiter:
    """Saturation to [lo, hi] and slew limit (units per second) of an output vector.

    ``limit(v, dt_s)`` returns (limited, saturated flags). Non-finite input raises ValueError:
    it must never be turned into an actuator value.
    """

    lo: np.ndarray
    hi: np.ndarray
    slew_per_s: np.ndarray
    _prev: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._lo = np.asarray(self.lo, dtype=float).tolist()
        self._hi = np.asarray(self.hi, dtype=float).tolist()
        self._slew = np.asarray(self.slew_per_s, dtype=float).tolist()

    def reset(self, value=None) -> None:
        self._prev = None if value is None else np.asarray(value, dtype=float).copy()

    def limit(self, v, dt_s: float) -> tuple[np.ndarray, tuple[bool, ...]]:
        vals = [float(x) for x in v]  # scalar maths: a 4-vector every cycle
        if not all(math.isfinite(x) for x in vals):
            raise ValueError(f"non-finite output {vals}")
        out = [min(max(x, a), b) for x, a, b in zip(vals, self._lo, self._hi)]
        if self._prev is not None and dt_s > 0:
            out = [min(max(x, p - r * dt_s), p + r * dt_s) for x, p, r in zip(out, self._prev.tolist(), self._slew)]
        arr = np.array(out)
        self._prev = arr.copy()
        return arr, tuple(abs(a - b) > 1e-12 for a, b in zip(out, vals))


def input_limiter(profile, full_travel_s: float = 0.1) -> OutputLimiter:
    """Limits of u_rad = [dcol, dlon, dlat, dped]: the profile's limits, full travel in ``full_travel_s``."""
    lo, hi = np.asarray(profile.u_min_rad, dtype=float), np.asarray(profile.u_max_rad, dtype=float)
    return OutputLimiter(lo, hi, (hi - lo) / full_travel_s)


def rates_limiter(envelope: Envelope, full_travel_s: float = 0.1) -> OutputLimiter:
    """Limits of [p*, q*, r*, thrust01]: +-max_rate, thrust 0..1; slew: full range in ``full_travel_s``."""
    r = envelope.max_rate_rad_s
    lo, hi = np.array([-r, -r, -r, 0.0]), np.array([r, r, r, 1.0])
    return OutputLimiter(lo, hi, (hi - lo) / full_travel_s)


class State(Enum):
    STARTING = "starting"
    ACTIVE = "active"
    TRIPPED = "tripped"


class Action(Enum):
    COMMAND = "command"  # send this cycle's setpoint
    HOLD = "hold"  # no new telemetry yet: resend the previous setpoint (streams must not stop)
    STOP = "stop"  # stop commanding: pilot/autopilot changed the mode (nothing requested)
    FAILSAFE = "failsafe"  # stop commanding and request the fallback mode
    COMPLETE = "complete"  # mission done: stop commanding and hand back in the fallback mode


class Cause(Enum):
    """Why a flight ends (the text of a Decision says the details)."""

    COMPLETE = "mission complete"
    DISARMED = "disarmed in flight"
    MODE_CHANGED = "mode changed"
    HEARTBEAT_LOST = "heartbeat lost"
    TELEMETRY_STALE = "telemetry stale"
    LOOP_STALLED = "bridge loop stalled"
    ENVELOPE = "envelope"
    ESTIMATE_DEGRADED = "estimate degraded"
    CONTROLLER_FAULT = "controller fault"
    LINK_LOST = "link lost"
    LOCKSTEP_TIMEOUT = "lockstep timeout"
    SIGNAL = "signal"
    ABORTED = "aborted"
    CRASHED = "bridge crashed"

    @property
    def link_dead(self) -> bool:
        """Nothing can be sent any more: the hand-back only stops."""
        return self is Cause.LINK_LOST


@dataclass(frozen=True)
class Decision:
    action: Action
    reason: str | None = None
    cause: Cause | None = None


@dataclass(frozen=True)
class CycleInputs:
    now_s: float
    telemetry_age_s: float
    heartbeat_age_s: float
    mode_ok: bool
    mode: str
    new_telemetry: bool
    envelope_violation: str | None = None
    telemetry_time_s: float = 0.0  # the sample's own time: envelope persistence is measured in it
    armed: bool = True  # HEARTBEAT's armed flag
    telemetry_note: str | None = None  # what the session saw of the streams (why telemetry may be stale)
    loop_gap_s: float = 0.0  # since the previous tick, on the loop's clock (a stalled process: large)
    estimate_problem: str | None = None  # what the autopilot reports wrong with its position estimate


@dataclass
class FailsafeMonitor:
    """Latching failsafe state machine: STARTING -> ACTIVE -> TRIPPED (never back).

    A loop gap longer than ``stall_limit_s`` (default: twice the telemetry timeout) is a stalled
    process (SIGSTOP, a frozen companion computer): the samples read on resuming are fresh, but the
    law's state and the autopilot's (its GUIDED timeout) moved on without us, so the bridge hands
    back. Twice: a gap of one telemetry timeout is a busy host's scheduling, which the stale check
    already forgives (samples waiting in the socket are read first); a setpoint whose estimate is
    older than the telemetry timeout at its send is never sent (``FlightCore.late``)."""

    telemetry_timeout_s: float = DEFAULT_TELEMETRY_TIMEOUT_S
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S
    envelope_persist_s: float = DEFAULT_ENVELOPE_PERSIST_S
    stall_limit_s: float | None = None
    estimate_persist_s: float = DEFAULT_ESTIMATE_PERSIST_S
    state: State = State.STARTING
    reason: str | None = None
    action: Action | None = None
    cause: Cause | None = None
    trips: list = field(default_factory=list)
    _outside_since_s: float | None = None
    _degraded_since_s: float | None = None

    def activate(self) -> None:
        if self.state is State.STARTING:
            self.state = State.ACTIVE

    def stall_limit(self) -> float:
        return 2.0 * self.telemetry_timeout_s if self.stall_limit_s is None else self.stall_limit_s

    def trip(self, action: Action, reason: str, cause: Cause) -> Decision:
        if self.state is not State.TRIPPED:
            self.state, self.reason, self.action, self.cause = State.TRIPPED, reason, action, cause
            self.trips.append(reason)
        return Decision(self.action, self.reason, self.cause)

    def evaluate(self, c: CycleInputs) -> Decision:
        """One cycle's decision. Order: disarm, then pilot override (it always wins), then our own
        loop, then link health, then the envelope."""
        if self.state is State.TRIPPED:
            return Decision(self.action, self.reason, self.cause)
        if self.state is State.ACTIVE and not c.armed:
            return self.trip(Action.STOP, "vehicle disarmed in flight (by a pilot, another GCS or the autopilot's "
                                          "own failsafe): stopped commanding", Cause.DISARMED)
        if self.state is State.ACTIVE and not c.mode_ok:
            return self.trip(Action.STOP, f"mode changed to {c.mode} by pilot or autopilot: stopped commanding",
                             Cause.MODE_CHANGED)
        stall_s = self.stall_limit()
        if c.loop_gap_s > stall_s:
            return self.trip(Action.FAILSAFE, f"bridge loop stalled for {c.loop_gap_s * 1e3:.0f} ms (limit "
                                              f"{stall_s * 1e3:.0f} ms): no setpoint from a law that missed the "
                                              f"flight", Cause.LOOP_STALLED)
        if c.heartbeat_age_s > self.heartbeat_timeout_s:
            return self.trip(Action.FAILSAFE, f"autopilot heartbeat lost for {c.heartbeat_age_s:.2f} s "
                                              f"(limit {self.heartbeat_timeout_s:.2f} s)", Cause.HEARTBEAT_LOST)
        if c.telemetry_age_s > self.telemetry_timeout_s:
            return self.trip(Action.FAILSAFE, f"telemetry stale for {c.telemetry_age_s * 1e3:.0f} ms "
                                              f"(limit {self.telemetry_timeout_s * 1e3:.0f} ms)"
                                              + (f"; {c.telemetry_note}" if c.telemetry_note else ""),
                             Cause.TELEMETRY_STALE)
        if c.estimate_problem:
            if self._degraded_since_s is None:
                self._degraded_since_s = c.now_s
            degraded_s = c.now_s - self._degraded_since_s
            if degraded_s >= self.estimate_persist_s:
                return self.trip(Action.FAILSAFE, f"the autopilot's position estimate degraded: {c.estimate_problem} "
                                                  f"(for {degraded_s:.1f} s)", Cause.ESTIMATE_DEGRADED)
        else:
            self._degraded_since_s = None
        if c.envelope_violation:
            if self._outside_since_s is None:
                self._outside_since_s = c.telemetry_time_s
            outside_s = c.telemetry_time_s - self._outside_since_s
            if outside_s >= self.envelope_persist_s:
                return self.trip(Action.FAILSAFE, f"envelope: {c.envelope_violation} (for {outside_s:.2f} s)",
                                 Cause.ENVELOPE)
        elif c.new_telemetry:
            self._outside_since_s = None
        return Decision(Action.COMMAND if c.new_telemetry else Action.HOLD)
