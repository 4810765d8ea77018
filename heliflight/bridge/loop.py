"""Loop timing: a fixed-rate scheduler with absolute deadlines, and a telemetry-driven one for lockstep.

``FixedRateScheduler``: tick k is due at t0 + k T on an injected monotonic clock, so timing errors
never accumulate (no drift). While waiting it calls ``service(timeout_s)`` (the link's receive),
so telemetry is handled up to the deadline. A tick that starts later than the next deadline is an
overrun: the missed deadlines are counted and skipped (the grid is kept, no burst of catch-up
cycles: one late tick now, then back on the grid). ``LockstepScheduler`` ticks when the SITL's step-complete marker arrives instead.
Both record the achieved periods and a telemetry-to-setpoint latency per cycle.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class LoopStats:
    rate_hz: float
    periods_s: list[float] = field(default_factory=list)
    latencies_s: list[float] = field(default_factory=list)
    overruns: int = 0
    cycles: int = 0

    def summary(self) -> dict:
        """Achieved rate, period p50/p99 and jitter, overruns, latency p50/p99 (ms)."""
        per = np.asarray(self.periods_s) * 1e3
        lat = np.asarray([v for v in self.latencies_s if math.isfinite(v)]) * 1e3

        def pct(a, q):
            return float(np.percentile(a, q)) if a.size else math.nan

        nominal_ms = 1e3 / self.rate_hz
        return {
            "rate_hz": float(self.rate_hz),
            "achieved_rate_hz": float(1e3 / np.mean(per)) if per.size else math.nan,
            "period_p50_ms": pct(per, 50),
            "period_p99_ms": pct(per, 99),
            "jitter_p50_ms": pct(np.abs(per - nominal_ms), 50),
            "jitter_p99_ms": pct(np.abs(per - nominal_ms), 99),
            "overruns": int(self.overruns),
            "cycles": int(self.cycles),
            "latency_p50_ms": pct(lat, 50),
            "latency_p99_ms": pct(lat, 99),
        }


class FixedRateScheduler:
    """Ticks at absolute deadlines t0 + k / rate_hz on ``clock``."""

    def __init__(self, rate_hz: float, clock: Callable[[], float] = time.monotonic):
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"loop rate must be in (0, 1000] Hz, got {rate_hz}")
        self.period_s = 1.0 / rate_hz
        self.clock = clock
        self.stats = LoopStats(rate_hz)
        self._t0: float | None = None
        self._k = 0
        self._last_tick: float | None = None

    @property
    def next_deadline_s(self) -> float:
        return self._t0 + self._k * self.period_s

    def start(self) -> None:
        self._t0 = self.clock()
        self._k = 0
        self._last_tick = None

    def wait_next(self, service: Callable[[float], object]) -> float:
        """Service I/O until the next deadline, then return the tick time (clock)."""
        if self._t0 is None:
            self.start()
        now = self.clock()
        deadline = self.next_deadline_s
        if now > deadline:  # the last cycle overran its period: tick now, skip older missed ticks
            self.stats.overruns += 1
            self._k += int((now - deadline) / self.period_s)
            deadline = now
        while now < deadline:
            service(deadline - now)
            now = self.clock()
        self._k += 1
        if self._last_tick is not None:
            self.stats.periods_s.append(now - self._last_tick)
        self._last_tick = now
        self.stats.cycles += 1
        return now


class LockstepScheduler:
    """Ticks when ``ready()`` turns true (a new step-complete marker), servicing I/O until then.

    The SITL answers every setpoint with one marker, so exactly one step is in flight; the
    bridge stops the free-running LOCAL_POSITION_NED stream first so that only markers tick.

    ``wait_next`` returns None if nothing arrived within ``timeout_s`` (the caller fails safe).
    """

    def __init__(self, rate_hz: float, ready: Callable[[], bool], timeout_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic):
        self.period_s = 1.0 / rate_hz
        self.ready = ready
        self.timeout_s = timeout_s
        self.clock = clock
        self.stats = LoopStats(rate_hz)
        self._last_tick: float | None = None
        self._kick = False

    def start(self, kick: bool = True) -> None:
        """``kick``: the first tick is immediate (its setpoint starts the SITL stepping)."""
        self._last_tick = None
        self._kick = kick

    def wait_next(self, service: Callable[[float], object]) -> float | None:
        now = self.clock()
        if self._kick:
            self._kick = False
            self._last_tick = now
            self.stats.cycles += 1
            return now
        deadline = now + self.timeout_s
        while not self.ready():
            if now >= deadline:
                return None
            service(min(deadline - now, 0.05))
            now = self.clock()
        if self._last_tick is not None:
            self.stats.periods_s.append(now - self._last_tick)
        self._last_tick = now
        self.stats.cycles += 1
        return now
