"""Loop timing: a fixed-rate scheduler with absolute deadlines, a telemetry-driven one with a clock
deadline (real time), and a step-marker-driven one for lockstep.

``FixedRateScheduler``: tick k is due at t0 + k T on an injected monotonic clock, so timing errors
never accumulate (no drift). While waiting it calls ``service(timeout_s)`` (the link's receive),
so telemetry is handled up to the deadline. A tick that starts later than the next deadline is an
overrun: the missed deadlines are counted and skipped (the grid is kept, no burst of catch-up
cycles: one late tick now, then back on the grid). ``TelemetryDrivenScheduler`` ticks as soon as a
new sample has arrived, so the law acts on it at once, with a clock deadline that keeps the rate
when telemetry is late. ``LockstepScheduler`` ticks when the SITL's step-complete marker arrives.
All record the achieved periods and a telemetry-to-setpoint latency per cycle, in ``Durations``:
bounded memory, however long the flight.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


class Durations:
    """A stream of durations (s) in bounded memory: 1 us bins up to 50 ms, each with the mean of its
    values; longer (or negative) ones kept exactly (stalls: rare). Percentiles as numpy's default
    (linear between order statistics), of the bins' means: exact for repeated values, else within 1 us."""

    BIN_S = 1e-6
    BINS = 50_000

    def __init__(self) -> None:
        self._n = [0] * self.BINS
        self._sum = [0.0] * self.BINS
        self._other: list[float] = []
        self.count = 0
        self.total_s = 0.0

    def add(self, v: float) -> None:
        """One value; NaN is skipped."""
        if v != v:
            return
        self.count += 1
        self.total_s += v
        i = int(v / self.BIN_S) if v >= 0.0 else -1
        if i < self.BINS and i >= 0:
            self._n[i] += 1
            self._sum[i] += v
        else:
            self._other.append(v)

    def mean(self) -> float:
        return self.total_s / self.count if self.count else math.nan

    def percentile(self, q: float) -> float:
        if not self.count:
            return math.nan
        n = np.asarray(self._n)
        nz = np.flatnonzero(n)
        values = np.concatenate((np.asarray(self._sum)[nz] / n[nz], self._other))
        counts = np.concatenate((n[nz], np.ones(len(self._other), dtype=int)))
        order = np.argsort(values, kind="stable")
        values, cum = values[order], np.cumsum(counts[order])
        h = (self.count - 1) * q / 100.0
        lo = int(math.floor(h))

        def stat(k: int) -> float:  # the k-th smallest value (0-based)
            return float(values[np.searchsorted(cum, k, side="right")])

        v_lo = stat(lo)
        return v_lo if lo + 1 >= self.count else v_lo + (h - lo) * (stat(lo + 1) - v_lo)


@dataclass
class LoopStats:
    rate_hz: float
    periods: Durations = field(default_factory=Durations)
    jitters: Durations = field(default_factory=Durations)  # |period - 1/rate_hz|
    latencies: Durations = field(default_factory=Durations)
    overruns: int = 0
    cycles: int = 0
    cpu_s: float = math.nan  # the process's CPU time from the first tick to the hand-back (start-up excluded)
    # the samples' own stamps (the autopilot's clock) at the first and the last tick: the rate the
    # law ran at in the autopilot's time, which a SITL at SIM_SPEEDUP > 1 runs faster than the wall's
    first_sample_s: float = math.nan
    last_sample_s: float = math.nan

    def add_period(self, period_s: float) -> None:
        self.periods.add(period_s)
        self.jitters.add(abs(period_s - 1.0 / self.rate_hz))

    def summary(self) -> dict:
        """Achieved rate, period p50/p99 and jitter, overruns, latency p50/p99 (ms), CPU per cycle (us)."""
        per, jit, lat = self.periods, self.jitters, self.latencies
        return {
            "rate_hz": float(self.rate_hz),
            "achieved_rate_hz": 1.0 / per.mean() if per.count else math.nan,
            "period_p50_ms": per.percentile(50) * 1e3,
            "period_p99_ms": per.percentile(99) * 1e3,
            "jitter_p50_ms": jit.percentile(50) * 1e3,
            "jitter_p99_ms": jit.percentile(99) * 1e3,
            "overruns": int(self.overruns),
            "cycles": int(self.cycles),
            "latency_p50_ms": lat.percentile(50) * 1e3,
            "latency_p99_ms": lat.percentile(99) * 1e3,
            "cpu_per_cycle_us": self.cpu_s / self.cycles * 1e6 if self.cycles else math.nan,
            "rate_autopilot_clock_hz": self.rate_autopilot_clock_hz(),
        }

    def rate_autopilot_clock_hz(self) -> float:
        """Ticks per second of the samples' own clock (NaN without two stamped ticks)."""
        span = self.last_sample_s - self.first_sample_s
        return (self.cycles - 1) / span if self.cycles > 1 and span > 0 else math.nan

    def sample_used(self, stamp_s: float) -> None:
        if stamp_s == stamp_s:
            if self.first_sample_s != self.first_sample_s:
                self.first_sample_s = stamp_s
            self.last_sample_s = stamp_s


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
            self.stats.add_period(now - self._last_tick)
        self._last_tick = now
        self.stats.cycles += 1
        return now


CATCH_UP_READS = 256  # at most this many queued messages read at once (a 100 ms backlog at 400 Hz: ~100)


class TelemetryDrivenScheduler:
    """Ticks as soon as a new sample has arrived, with the clock as the deadline.

    ``sample_time()`` is the newest sample's timestamp (the sender's clock, s; NaN before the
    first). It is the "new sample arrived" predicate kept by the scheduler: a sample is new when
    its stamp differs from the one the last tick used, and the stamps (free of arrival jitter)
    also decimate a stream faster than the loop (the bridge asks for twice the loop rate):
    - a sample stamped at least ``min_spacing_fraction`` T after the last one used starts the
      next cycle the moment it arrives (T = 1 / rate_hz);
    - one stamped closer is passed over for the next; if none comes by the deadline it is taken;
    - with no new sample at all the tick comes at the deadline t + T (1 + ``late_fraction``),
      t the last tick (the caller then holds); without telemetry the deadlines continue on a
      grid of period T (the rate is kept, no drift, no catch-up burst).
    Before a tick the queue is drained (``service(0)`` while it says a message came, or while that
    brings newer samples), so the law acts on the newest sample even after an overrun; at the
    deadline the queue is read first, so samples that arrived while this process stalled are not
    taken for missing ones. ``poll_s`` > 0: from poll_s before the
    sample due one period after the last tick until the tick, the wait polls (``service(0)``)
    instead of sleeping: a core (a virtual CPU above all) woken from idle starts the cycle late
    and cold. It costs that much CPU per period; the in-process SITL needs 0 (it shares the GIL). A cycle whose wait starts more than a
    period after the previous tick is an overrun. The telemetry-to-setpoint latency is the
    caller's (``stats.latencies.add``).
    """

    def __init__(self, rate_hz: float, sample_time: Callable[[], float],
                 clock: Callable[[], float] = time.monotonic, min_spacing_fraction: float = 0.75,
                 late_fraction: float = 0.5, poll_s: float = 0.0):
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"loop rate must be in (0, 1000] Hz, got {rate_hz}")
        if not (0.0 <= min_spacing_fraction <= 1.0 and 0.0 < late_fraction <= 1.0):
            raise ValueError("need 0 <= min_spacing_fraction <= 1 and 0 < late_fraction <= 1")
        if not poll_s >= 0.0:
            raise ValueError(f"poll_s must be >= 0 s, got {poll_s!r}")
        self.period_s = 1.0 / rate_hz
        self.sample_time = sample_time
        self.clock = clock
        self.min_spacing_s = min_spacing_fraction * self.period_s
        self.late_s = late_fraction * self.period_s
        self.poll_s = float(poll_s)
        self.stats = LoopStats(rate_hz)
        self.late_ticks = 0
        """Ticks at the deadline, without a new sample."""
        self.gap_s = 0.0
        """Clock time between the last two ticks (a stalled process: long)."""
        self.force_new = False  # real time: a tick steps the law only on a newer sample
        self.world_waits = False
        self._last_tick: float | None = None
        self._used = math.nan
        self._deadline = math.inf

    def start(self) -> None:
        """The first tick waits for a sample newer than the one at hand now (its estimate is
        then freshly received, even after a slow start-up such as loading compiled code)."""
        self._last_tick = None
        self._used = self.sample_time()
        self._deadline = self.clock() + self.period_s + self.late_s

    def _newest(self) -> float | None:
        """The newest sample's stamp if it is new (not the one the last tick used), else None."""
        t = self.sample_time()
        return None if t != t or t == self._used else t

    def _drain(self, service: Callable[[float], object], newest: float, max_reads: int = 0) -> float:
        """Read what is already queued (service(0)): a backlog is skipped to its newest sample, and a
        message completing the sample (attitude right after position) is read before the cycle.
        Reads on while ``service`` says a message came (other messages may sit between samples),
        else while the reads bring newer samples; at most ``max_reads`` (CATCH_UP_READS)."""
        for _ in range(max_reads or CATCH_UP_READS):
            got = service(0.0)
            t = self._newest()
            if t is not None and t != newest:
                newest = t
            elif not got:
                break
        return newest

    def _wait_s(self, now: float) -> float:
        """How long the next ``service`` may sleep: to the deadline, or, with ``poll_s``, to poll_s
        before the sample due next, and not at all from then on."""
        wait = max(self._deadline - now, 0.0)
        if self.poll_s > 0.0 and self._last_tick is not None:
            return max(0.0, min(wait, self._last_tick + self.period_s - self.poll_s - now))
        return wait

    def wait_next(self, service: Callable[[float], object]) -> float:
        """Service I/O until the tick (see the class docstring); returns the tick time (clock)."""
        if not math.isfinite(self._deadline):
            self.start()
        now = self.clock()
        last = self._last_tick
        if last is not None and now - last > self.period_s:
            self.stats.overruns += 1
        polled = False  # decide on the deadline only after one look at what is queued
        caught_up = False
        while True:
            newest = self._newest()
            spaced = newest is not None and not (newest - self._used < self.min_spacing_s)  # NaN used: spaced
            if spaced or (newest is not None and polled and now >= self._deadline):
                self._used = self._drain(service, newest)
                self._deadline = now + self.period_s + self.late_s
                break
            if polled and now >= self._deadline and not caught_up:
                # before a late tick, read what is queued: after this process stalled, samples that
                # arrived meanwhile wait in the socket (the staleness check must not count them)
                caught_up = True
                for _ in range(CATCH_UP_READS):
                    if not service(0.0) or self._newest() is not None:
                        break
                now = self.clock()
                continue
            if polled and now >= self._deadline:
                self.late_ticks += 1
                # the grid continues from the missed deadline; one late tick now, no catch-up burst
                self._deadline += self.period_s * max(1.0, math.floor((now - self._deadline) / self.period_s) + 1.0)
                break
            service(self._wait_s(now))
            polled = True
            now = self.clock()
        if last is not None:
            self.stats.add_period(now - last)
        self.stats.sample_used(self._used)
        self.gap_s = now - last if last is not None else 0.0
        self._last_tick = now
        self.stats.cycles += 1
        return now

    @staticmethod
    def heartbeat_age_s(wall_age_s: float, telemetry_age_s: float) -> float:
        return wall_age_s


class LockstepScheduler:
    """Ticks when ``ready()`` turns true (a new step-complete marker), servicing I/O until then.

    The SITL answers every setpoint with one marker, so exactly one step is in flight; the
    bridge stops the free-running LOCAL_POSITION_NED stream first so that only markers tick.

    ``wait_next`` returns None if nothing arrived within ``timeout_s`` (the caller fails safe). The
    simulated world waits for the bridge, so a slow tick is no stall (``gap_s`` 0) and ages are
    the smaller of the wall clock's and the SITL's (it may run slower or faster than real time).
    """

    gap_s = 0.0
    world_waits = True

    def __init__(self, rate_hz: float, ready: Callable[[], bool], timeout_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic):
        self.period_s = 1.0 / rate_hz
        self.ready = ready
        self.timeout_s = timeout_s
        self.clock = clock
        self.stats = LoopStats(rate_hz)
        self._last_tick: float | None = None
        self._kick = False
        self.force_new = False

    def start(self, kick: bool = True) -> None:
        """``kick``: the first tick is immediate (its setpoint starts the SITL stepping)."""
        self._last_tick = None
        self._kick = kick
        self.force_new = False

    @staticmethod
    def heartbeat_age_s(wall_age_s: float, telemetry_age_s: float) -> float:
        return min(wall_age_s, telemetry_age_s)

    def wait_next(self, service: Callable[[float], object]) -> float | None:
        now = self.clock()
        self.force_new = self._kick  # the kick-off tick steps the law on the sample at hand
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
            self.stats.add_period(now - self._last_tick)
        self._last_tick = now
        self.stats.cycles += 1
        return now
