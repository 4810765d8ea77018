"""The flight core: one tick's safety -> law -> output -> record row, with no link, no clock and no
autopilot in it. The loop (``flight``) reads the link and the clock into a ``Tick``, sends the
``Step``'s setpoint and writes its row; replay tests feed it recorded ticks.

Per tick: the failsafe monitor decides (``safety.FailsafeMonitor``: disarm, mode, loop stall,
heartbeat, telemetry age, the autopilot's report on its estimate, envelope on a new sample); on COMMAND the law steps on the estimate
against the mission's reference at mission time and the output limits and maps its command; on
HOLD (no new sample) the previous setpoint goes again; a fault in the law or the output (a
non-finite value) is a failsafe and nothing is sent. After the send, ``finish`` tells the law what
the servos do and builds the row (``heliflight.record_fields``: one layout for every writer).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.bridge.output import Output, Setpoint
from heliflight.bridge.safety import Action, Cause, CycleInputs, Decision, Envelope, FailsafeMonitor, State
from heliflight.record_fields import record_row
from heliflight.types import DISTURBANCE_NAMES, ControlCommand, Reference, StateEstimate

_NAN4 = np.full(4, math.nan)


@dataclass(frozen=True)
class Tick:
    """What the loop read for one tick (the link's and the clock's values, already taken)."""

    now_s: float  # the loop's clock
    est: StateEstimate
    telemetry_age_s: float
    heartbeat_age_s: float
    mode_ok: bool  # the autopilot is in the take-over mode
    mode: str
    armed: bool
    loop_gap_s: float = 0.0  # since the previous tick on the loop's clock (lockstep: 0, the world waits)
    force_new: bool = False  # step the law even without a newer sample (lockstep's first tick)
    world_waits: bool = False  # lockstep: the simulated world waits for the setpoint (no stall possible)
    stream_note: str | None = None
    estimate_problem: str | None = None  # the autopilot's own report (EKF flags, GPS fix) on its estimate


@dataclass
class Step:
    """One tick's outcome: ``decision`` ends the flight (nothing is sent); else ``setpoint`` goes out."""

    decision: Decision | None
    setpoint: Setpoint | None = None
    t_m: float = math.nan  # mission time of the sample (0 before take-over)
    est: StateEstimate | None = None
    ref: Reference | None = None
    cmd: ControlCommand | None = None
    period_s: float = math.nan
    overrun: bool = False
    held: bool = False  # a HOLD: the previous setpoint again, the law not stepped


class FlightCore:
    """Holds the law, the output, the mission and the monitor between ticks (see the module docstring)."""

    def __init__(self, monitor: FailsafeMonitor, envelope: Envelope, output: Output, ctrl, mission, rate_hz: float):
        self.monitor, self.envelope, self.output, self.ctrl, self.mission = monitor, envelope, output, ctrl, mission
        self.rate_hz = float(rate_hz)
        self.active = False
        self.t0_tel_s = math.nan
        self.last_t_s = math.nan  # the sample time the law last stepped on
        self._prev_now_s: float | None = None

    def start_streaming(self, t_tel_s: float) -> None:
        self.last_t_s = t_tel_s

    def take_over(self, mission, t_tel_s: float) -> None:
        """The autopilot confirmed the take-over mode: mission time starts now, the law from rest."""
        self.mission, self.active, self.t0_tel_s = mission, True, t_tel_s
        self.monitor.activate()
        if self.ctrl is not None:
            self.ctrl.reset()
        self.output.reset()

    def fail(self, reason: str, cause: Cause) -> Decision:
        """A fault outside the tick (the link, the scheduler): the monitor latches it."""
        return self.monitor.trip(Action.FAILSAFE, reason, cause)

    def step(self, tick: Tick, overrun: bool = False) -> Step:
        est = tick.est
        t_tel = est.t_s
        new = t_tel > self.last_t_s or tick.force_new
        violation = self.envelope.violation(est) if self.active and new else None
        d = self.monitor.evaluate(CycleInputs(tick.now_s, tick.telemetry_age_s, tick.heartbeat_age_s, tick.mode_ok,
                                              tick.mode, new, violation, t_tel, tick.armed, tick.stream_note,
                                              tick.loop_gap_s, tick.estimate_problem))
        if d.action in (Action.STOP, Action.FAILSAFE):
            return Step(d)
        period = tick.now_s - self._prev_now_s if self._prev_now_s is not None else math.nan
        self._prev_now_s = tick.now_s
        if d.action is Action.HOLD:  # no new sample: keep the stream alive, do not step the law
            return Step(None, self.output.last, held=True, period_s=period)
        dt = min(max(t_tel - self.last_t_s, 1e-4), 0.1) if math.isfinite(self.last_t_s) else 1.0 / self.rate_hz
        self.last_t_s = t_tel
        t_m = t_tel - self.t0_tel_s if self.active else 0.0
        ref = self.mission.trajectory(min(t_m, self.mission.duration_s))
        cmd = None
        try:
            if self.ctrl is not None:
                cmd = self.ctrl.update(est, ref, dt)
                sp = self.output.from_command(cmd, dt)
            else:
                sp = self.output.from_reference(ref)
        except (ValueError, ZeroDivisionError, FloatingPointError) as exc:
            return Step(self.fail(f"controller/output fault: {exc}", Cause.CONTROLLER_FAULT))
        return Step(None, sp, t_m, est, ref, cmd, period, overrun)

    def late(self, tick: Tick, send_now_s: float) -> Decision | None:
        """Just before the send: a process stalled between the tick and now (longer than the stall
        limit) would send a setpoint computed from an old estimate; it hands back instead."""
        stalled_s = send_now_s - tick.now_s
        if tick.world_waits:
            return None
        limit_s = self.monitor.telemetry_timeout_s  # the estimate would be older than stale at the send
        if self.monitor.state is not State.TRIPPED and stalled_s > limit_s:
            return self.fail(f"bridge loop stalled for {stalled_s * 1e3:.0f} ms before the send (limit "
                             f"{limit_s * 1e3:.0f} ms): the setpoint was computed from an old estimate, not sent",
                             Cause.LOOP_STALLED)
        return None

    def finish(self, step: Step, latency_s: float, telemetry_age_s: float, truth=None) -> list[float] | None:
        """After the send: the law hears what the servos do; the record row (None before take-over,
        on a HOLD or when the step ended the flight). ``truth``: (rigid12, d6) of a simulator."""
        sp, cmd = step.setpoint, step.cmd
        if step.decision is not None or step.held or sp is None:
            return None
        if cmd is not None and any(abs(a - b) > 1e-9 for a, b in zip(sp.u_applied_rad.tolist(), cmd.u_rad.tolist())):
            self.ctrl.feedback_applied(sp.u_applied_rad)  # observers see what the servos do (before the next update)
        if not self.active:
            return None
        d_hat = np.full(6, math.nan)
        if self.ctrl is not None:
            st = self.ctrl.observer_status()
            if st is not None and tuple(st.names) == DISTURBANCE_NAMES:
                d_hat = np.asarray(st.d_hat, dtype=float)
        if cmd is not None:
            u, rates, tm = sp.u_applied_rad, cmd.rates_sp_frd_rad_s, cmd.thrust_per_mass_m_s2
            if sp.kind == "rates":  # only the collective is ours; the autopilot's rate loop sets the rest
                u = np.array([u[0], math.nan, math.nan, math.nan])
        else:
            u, rates, tm = _NAN4, np.full(3, math.nan), math.nan
        truth_d = truth_pos = None
        if truth is not None:
            rigid, truth_d = truth
            truth_pos = np.asarray(rigid, dtype=float)[0:3]
        return record_row(step.t_m, step.est, step.ref.pos_ned_m[0], float(step.ref.yaw_rad[0]), u, sp.saturated,
                          rates, tm, d_hat, truth_d, truth_pos,
                          (step.period_s, float(step.overrun), latency_s, telemetry_age_s))

    def is_complete(self, step: Step) -> Decision | None:
        if self.active and step.decision is None and not step.held and step.t_m >= self.mission.duration_s:
            return Decision(Action.COMPLETE, "mission complete", Cause.COMPLETE)
        return None
