"""Pre-take-over check of the ArduPilot servo-level path (``heliflight_act.lua``, docs/setup.md).

While the firmware flies (GUIDED hover, before take-over) or on the ground armed with the interlock
low: command one channel's current output plus a small offset for ~0.3 s through
SET_ACTUATOR_CONTROL_TARGET, verify SERVO_OUTPUT_RAW follows within ``follow_cycles`` setpoint cycles
(at least ``MIN_FOLLOW_S``) plus one period of the SERVO_OUTPUT_RAW stream (the median measured during the check: the output is
seen only when the stream next reports it), stop, and verify the firmware's mixer has the channel back within HFA_TIMEOUT_MS + a margin.

Driven by small callables (``ActuatorOps``) so it runs over a live link or a test double; the delays
are measured on the host clock at SERVO_OUTPUT_RAW arrival (so they include the telemetry latency and
the SERVO_OUTPUT_RAW period: stream that at twice the setpoint rate; on ArduPilot 4.5.7 SITL a
100 Hz request gives ~67 Hz, a 200 Hz request 200 Hz).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

READY_TEXT = "heliflight_act: ready"
# the follow is measured through the link both ways and the host's scheduling: below this a limit of
# setpoint cycles (10 ms at 200 Hz) measures them, not the servo path (measured on our SITL under
# load: 21 ms at 200 Hz; on the firmware alone: 8 ms)
MIN_FOLLOW_S = 0.02
PWM_MIN_US, PWM_MAX_US = 800, 2200  # the script's accepted range


@dataclass(frozen=True)
class ActuatorOps:
    """``send_pwm({channel: pwm_us})`` one setpoint; ``latest_servo()`` -> (arrival time s, pwm per
    channel 1..16 as a tuple) of the newest SERVO_OUTPUT_RAW or None; ``pump(max_s)`` services the link
    for up to ``max_s``; ``clock()`` monotonic seconds; ``ready_seen()`` whether the script's ready line
    was seen since boot (None: not known, not checked)."""

    send_pwm: Callable[[dict[int, int]], None]
    latest_servo: Callable[[], tuple[float, tuple[int, ...]] | None]
    pump: Callable[[float], None]
    clock: Callable[[], float]
    ready_seen: Callable[[], bool] | None = None


@dataclass(frozen=True)
class CheckResult:
    ok: bool
    reason: str
    channel: int
    base_pwm_us: int | None = None
    commanded_pwm_us: int | None = None
    follow_delay_s: float | None = None  # first setpoint sent -> SERVO_OUTPUT_RAW shows it
    release_delay_s: float | None = None  # last setpoint sent -> SERVO_OUTPUT_RAW no longer shows it
    samples_held: int = 0  # SERVO_OUTPUT_RAW samples at the commanded value while streaming


def _wait_sample(ops: ActuatorOps, after_s: float, until_s: float):
    while ops.clock() < until_s:
        s = ops.latest_servo()
        if s is not None and s[0] > after_s:
            return s
        ops.pump(min(0.01, max(0.0, until_s - ops.clock())))
    return None


def verify_actuator_path(ops: ActuatorOps, channel: int = 4, offset_us: int = 30, rate_hz: float = 100.0,
                         hold_s: float = 0.3, timeout_ms: float = 100.0, margin_s: float = 0.1,
                         follow_cycles: int = 2, tolerance_us: int = 1) -> CheckResult:
    """Command channel ``channel`` to its current output + ``offset_us`` and back; see the module doc."""
    if not 1 <= channel <= 8:
        return CheckResult(False, f"channel {channel}: the Lua path serves servo outputs 1..8", channel)
    if ops.ready_seen is not None and not ops.ready_seen():
        return CheckResult(False, f"script not running: no '{READY_TEXT}' since boot (is SCR_ENABLE 1 and "
                                  "heliflight_act.lua in the scripts folder? run heliflight setup ... --apply)", channel)
    t0 = ops.clock()
    # a sample sent after the request: a stream that ran slower before reaches its new rate after
    # the send it had scheduled (ArduPilot's deferred-message buckets, GCS_Common.cpp)
    held_before = ops.latest_servo()
    first = _wait_sample(ops, held_before[0] if held_before is not None else -float("inf"), t0 + 1.5)
    if first is None:
        return CheckResult(False, "no SERVO_OUTPUT_RAW within 1.5 s: request it at the setpoint rate", channel)
    base = int(first[1][channel - 1])
    target = base + offset_us if base + offset_us <= PWM_MAX_US - 100 else base - offset_us
    target = max(PWM_MIN_US, min(PWM_MAX_US, target))
    period = 1.0 / rate_hz
    t_first_send = ops.clock()
    t_follow = None
    held = 0
    last_seen = first[0]
    arrivals = [first[0]]
    k = 0
    t_last_send = t_first_send
    while True:
        now = ops.clock()
        if now - t_first_send >= hold_s:
            break
        ops.send_pwm({channel: target})
        t_last_send = now
        k += 1
        next_tick = t_first_send + k * period
        while ops.clock() < next_tick:
            ops.pump(max(0.0, next_tick - ops.clock()))
            s = ops.latest_servo()
            if s is not None and s[0] > last_seen:
                last_seen = s[0]
                arrivals.append(s[0])
                if abs(s[1][channel - 1] - target) <= tolerance_us:
                    held += 1
                    if t_follow is None:
                        t_follow = s[0]
    follow = None if t_follow is None else t_follow - t_first_send
    gaps = sorted(b - a for a, b in zip(arrivals, arrivals[1:]))
    stream_s = gaps[len(gaps) // 2] if gaps else period  # the follow is seen through this stream: up to a period late
    limit = max(follow_cycles * period, MIN_FOLLOW_S) + stream_s
    if follow is None:
        return CheckResult(False, f"SERVO_OUTPUT_RAW did not follow: channel {channel} stayed near {base} us while "
                                  f"{target} us was commanded for {hold_s:g} s (script not receiving "
                                  "SET_ACTUATOR_CONTROL_TARGET? wrong target system?)", channel, base, target)
    # release: the mixer takes the channel back when the script's hold times out
    t_back = None
    deadline = t_last_send + timeout_ms * 1e-3 + margin_s + 0.5
    while ops.clock() < deadline:
        s = _wait_sample(ops, last_seen, deadline)
        if s is None:
            break
        last_seen = s[0]
        if abs(s[1][channel - 1] - target) > tolerance_us:
            t_back = s[0]
            break
    release = None if t_back is None else t_back - t_last_send
    res = dict(channel=channel, base_pwm_us=base, commanded_pwm_us=target, follow_delay_s=follow,
               release_delay_s=release, samples_held=held)
    if follow > limit:
        return CheckResult(False, f"SERVO_OUTPUT_RAW followed too late: {follow * 1e3:.0f} ms > {follow_cycles} "
                                  f"cycles at {rate_hz:g} Hz (at least {MIN_FOLLOW_S * 1e3:.0f} ms) + one "
                                  f"SERVO_OUTPUT_RAW period ({stream_s * 1e3:.0f} ms) = {limit * 1e3:.0f} ms", **res)
    if release is None:
        return CheckResult(False, f"the autopilot's mixer did not take channel {channel} back within "
                                  f"{timeout_ms:g} ms + {margin_s * 1e3:.0f} ms after the stream stopped "
                                  "(HFA_TIMEOUT_MS too long?)", **res)
    if release > timeout_ms * 1e-3 + margin_s:
        return CheckResult(False, f"the mixer took channel {channel} back after {release * 1e3:.0f} ms, more than "
                                  f"the timeout {timeout_ms:g} ms + {margin_s * 1e3:.0f} ms", **res)
    return CheckResult(True, f"channel {channel}: followed in {follow * 1e3:.0f} ms, back to the mixer "
                             f"{release * 1e3:.0f} ms after the last setpoint", **res)


def ops_from_link(link, clock: Callable[[], float] | None = None,
                  on_message: Callable[[object], None] | None = None, ready_seen: bool | None = None) -> ActuatorOps:
    """``ActuatorOps`` over a ``heliflight.bridge.link.Link``: pump reads messages, keeps the newest
    SERVO_OUTPUT_RAW and watches STATUSTEXT for the ready line; other messages go to ``on_message``.
    ``ready_seen``: whether the ready line was already seen since boot (None = do not check it)."""
    from heliflight.bridge.link import ServoOutputRaw, StatusText

    clk = clock or time.monotonic
    state = {"servo": None, "ready": ready_seen}

    def pump(max_s: float) -> None:
        end = clk() + max_s
        while True:
            m = link.recv(max(0.0, end - clk()))
            if m is None:
                return
            if isinstance(m, ServoOutputRaw):
                state["servo"] = (clk(), m.pwm_us)
                return
            if isinstance(m, StatusText) and m.text.startswith(READY_TEXT):
                state["ready"] = True
            elif on_message is not None:
                on_message(m)
            if clk() >= end:
                return

    return ActuatorOps(send_pwm=link.send_servo_pwm, latest_servo=lambda: state["servo"], pump=pump, clock=clk,
                       ready_seen=None if ready_seen is None else (lambda: bool(state["ready"])))
