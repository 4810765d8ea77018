"""Fixed-rate scheduler on an injected clock: absolute deadlines, overruns, lockstep ticks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from heliflight.bridge.loop import FixedRateScheduler, LockstepScheduler


class FakeClock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def test_deadlines_are_absolute_no_drift_despite_late_wakeups():
    clk = FakeClock()
    s = FixedRateScheduler(200.0, clk)
    s.start()
    ticks = []

    def service(timeout):  # wakes 0.3 ms late every time, like a real select()
        clk.t += timeout + 0.0003

    for _ in range(1000):
        ticks.append(s.wait_next(service))
        clk.t += 0.001  # work of the cycle
    # tick k happens at t0 + k T + wake-up error, never accumulating
    t0 = 100.0
    assert ticks[-1] - (t0 + 999 * 0.005) == pytest.approx(0.0003, abs=1e-9)
    assert s.stats.overruns == 0
    summ = s.stats.summary()
    assert summ["achieved_rate_hz"] == pytest.approx(200.0, rel=1e-4)
    assert summ["period_p50_ms"] == pytest.approx(5.0, abs=1e-6)
    assert summ["period_p99_ms"] == pytest.approx(5.0, abs=1e-6)


def test_overrun_counted_and_grid_kept():
    clk = FakeClock(0.0)
    s = FixedRateScheduler(100.0, clk)
    s.start()
    service = lambda timeout: setattr(clk, "t", clk.t + timeout)  # noqa: E731
    s.wait_next(service)  # tick 0 at 0.00
    clk.t += 0.035  # a 35 ms cycle: deadlines 0.01, 0.02, 0.03 missed
    t = s.wait_next(service)
    assert t == pytest.approx(0.035)  # one late tick at once, no burst
    assert s.stats.overruns == 1
    t = s.wait_next(service)
    assert t == pytest.approx(0.04)  # back on the 10 ms grid
    clk.t += 0.002
    assert s.wait_next(service) == pytest.approx(0.05)
    assert s.stats.overruns == 1


def test_rate_limits():
    with pytest.raises(ValueError):
        FixedRateScheduler(0.0)
    FixedRateScheduler(400.0)


def test_lockstep_ticks_on_new_telemetry_and_times_out():
    clk = FakeClock(0.0)
    state = {"t_tel": 0.0, "last": 0.0}

    def service(timeout):
        clk.t += 0.001
        if clk.t >= 0.003 and state["t_tel"] == 0.0:
            state["t_tel"] = 0.01

    s = LockstepScheduler(100.0, lambda: state["t_tel"] > state["last"], timeout_s=0.5, clock=clk)
    assert s.wait_next(service) == pytest.approx(0.003)
    state["last"] = state["t_tel"]
    assert s.wait_next(service) is None  # nothing new within 0.5 s
    assert clk.t == pytest.approx(0.503, abs=1e-3)


def test_lockstep_kick_off_tick_is_immediate():
    clk = FakeClock(5.0)
    s = LockstepScheduler(100.0, lambda: False, timeout_s=0.1, clock=clk)
    s.start()  # kick: the first setpoint must go out without a marker (it starts the stepping)
    assert s.wait_next(lambda t: None) == 5.0
    assert s.wait_next(lambda t: setattr(clk, "t", clk.t + t)) is None


class FakeTelemetry:
    """Samples arriving at given clock times; ``service`` advances the clock to the next event."""

    def __init__(self, clk, arrivals):
        self.clk, self.arrivals, self.newest = clk, sorted(arrivals), math.nan

    def sample_time(self):
        return self.newest

    def service(self, timeout):
        """One message: the oldest one queued, else the next to arrive within ``timeout``."""
        last = -math.inf if math.isnan(self.newest) else self.newest
        nxt = next((a for a in self.arrivals if a > last), None)
        if nxt is not None and nxt <= self.clk.t + timeout:
            self.clk.t = max(self.clk.t, nxt)
            self.newest = nxt
        else:
            self.clk.t += timeout


def _run(rate_hz, arrivals, until_s, work_s=0.0002):
    from heliflight.bridge.loop import TelemetryDrivenScheduler

    clk = FakeClock(0.0)
    tel = FakeTelemetry(clk, arrivals)
    s = TelemetryDrivenScheduler(rate_hz, tel.sample_time, clk)
    s.start()
    ticks = []  # (tick time, sample used or None)
    while clk.t < until_s:
        used = s._used
        t = s.wait_next(tel.service)
        ticks.append((t, s._used if s._used != used else None))
        clk.t += work_s  # work of the cycle
    return s, ticks


def test_telemetry_driven_acts_on_each_sample_when_it_arrives():
    T = 0.0025
    arrivals = [0.0007 + k * T + (0.0004 if k % 3 == 0 else 0.0) for k in range(40)]  # 400 Hz, jittery
    s, ticks = _run(400.0, arrivals, arrivals[-1])
    assert [t for t, used in ticks] == pytest.approx(arrivals, abs=1e-12)  # zero wait, every sample
    assert all(used == t for t, used in ticks)
    assert s.stats.overruns == 0 and s.late_ticks == 0


def test_telemetry_faster_than_the_loop_is_decimated_without_delay():
    """The bridge streams at twice the loop rate: every other sample, each taken on arrival."""
    arrivals = [0.0013 + k * 0.005 for k in range(100)]  # 200 Hz telemetry, 100 Hz loop
    s, ticks = _run(100.0, arrivals, arrivals[-1] - 0.006)
    used = [u for _, u in ticks]
    assert all(t == u for t, u in ticks)
    assert len(used) == pytest.approx(50, abs=1)
    assert s.stats.summary()["period_p50_ms"] == pytest.approx(10.0, abs=1e-6)


def test_telemetry_gap_keeps_the_rate_on_the_deadline_grid():
    T = 0.0025
    arrivals = [0.0007 + k * T for k in range(40) if not 0.03 < 0.0007 + k * T < 0.045]
    s, ticks = _run(400.0, arrivals, 0.095)
    late = [t for t, used in ticks if used is None]
    assert len(late) == 6 and s.late_ticks == 6
    assert late[0] == pytest.approx(0.0282 + 1.5 * T)  # first deadline: half a period of grace
    assert all(b - a == pytest.approx(T) for a, b in zip(late, late[1:]))  # then the rate, no drift
    assert all(t == u for t, u in ticks if u is not None and t > 0.045)  # back on the samples at once


def test_telemetry_driven_counts_overruns():
    from heliflight.bridge.loop import TelemetryDrivenScheduler

    clk = FakeClock(0.0)
    tel = FakeTelemetry(clk, [0.001 + 0.01 * k for k in range(10)])
    s = TelemetryDrivenScheduler(100.0, tel.sample_time, clk)
    s.start()
    s.wait_next(tel.service)
    clk.t += 0.025  # a 25 ms cycle at 100 Hz
    t = s.wait_next(tel.service)
    assert s.stats.overruns == 1 and t == pytest.approx(0.026)  # at once, with the newest queued sample
    assert s._used == pytest.approx(0.021)



class FakeQueue:
    """A socket: attitude and position messages queue up while the process does not read; ``service``
    reads one (True) or waits up to ``timeout`` for the next (False if none came)."""

    def __init__(self, clk, msgs):
        self.clk, self.msgs, self.pos = clk, sorted(msgs), math.nan

    def sample_time(self):
        return self.pos

    def service(self, timeout):
        if self.msgs and self.msgs[0][0] <= self.clk.t + timeout:
            t, kind, stamp = self.msgs.pop(0)
            self.clk.t = max(self.clk.t, t)
            if kind == "pos":
                self.pos = stamp
            return True
        self.clk.t += timeout
        return False


def test_after_a_stall_the_queue_is_read_before_a_late_tick():
    """The process stalls 105 ms (host load): at the deadline the first message read is an attitude;
    the position samples queued behind it are read before deciding, so the tick uses the newest
    of them (the staleness check then sees fresh telemetry), not a late tick on stale data."""
    from heliflight.bridge.loop import TelemetryDrivenScheduler

    T = 0.0025
    msgs = [(k * T, "att", k * T) for k in range(80)] + [(k * T + 1e-4, "pos", k * T) for k in range(80)]
    clk = FakeClock(0.0)
    q = FakeQueue(clk, msgs)
    s = TelemetryDrivenScheduler(400.0, q.sample_time, clk)
    s.start()
    s.wait_next(q.service)
    s.wait_next(q.service)
    used_before = s._used
    clk.t += 0.105  # stalled: 42 attitude and position messages arrive meanwhile
    s.wait_next(q.service)
    assert s.late_ticks == 0 and s.stats.overruns == 1
    assert s._used > used_before + 0.1  # the newest queued sample, read in the same tick
    assert s._used >= clk.t - T


def test_poll_window_sleeps_until_poll_s_before_the_sample_due_then_polls_to_the_tick():
    """With ``poll_s`` the wait sleeps until poll_s before the sample due one period after the last
    tick and polls (timeout 0) from then on; the ticks are the arrivals, as without it."""
    from heliflight.bridge.loop import TelemetryDrivenScheduler

    T, poll = 0.0025, 0.0008
    arrivals = [0.0007 + k * T + (0.0003 if k % 3 == 0 else -0.0002) for k in range(20)]
    clk = FakeClock(0.0)
    tel = FakeTelemetry(clk, arrivals)
    calls = []  # (now, timeout, last tick)
    s = TelemetryDrivenScheduler(400.0, tel.sample_time, clk, poll_s=poll)

    def service(timeout):
        calls.append((clk.t, timeout, s._last_tick))
        tel.service(timeout)
        if timeout == 0.0:
            clk.t += 1e-5  # a poll takes time

    s.start()
    ticks = []
    while clk.t < arrivals[-1]:
        ticks.append(s.wait_next(service))
        clk.t += 0.0002
    assert ticks == pytest.approx(arrivals[:len(ticks)], abs=3e-5)  # within the polls' own time
    after_first = [c for c in calls if c[2] is not None]
    assert sum(1 for c in after_first if c[1] == 0.0) >= len(ticks)  # every cycle polled for its sample
    for now, timeout, last in after_first:
        if timeout > 0.0:  # a sleep never reaches into the poll window
            assert now + timeout <= last + T - poll + 1e-12
        else:
            assert now >= last + T - poll - 1e-12
    with pytest.raises(ValueError):
        TelemetryDrivenScheduler(400.0, tel.sample_time, clk, poll_s=-1.0)


class SpedUpTelemetry(FakeTelemetry):
    """A SITL at SIM_SPEEDUP 4: stamped on its own clock, four times the wall's."""

    def sample_time(self):
        return 4.0 * self.newest


@pytest.mark.parametrize("work_s, rate_autopilot_hz", [(0.0002, 100.0), (0.006, 1.0 / (4 * 0.006))])
def test_the_rate_in_the_autopilots_clock_shows_a_host_behind_a_sped_up_sitl(work_s, rate_autopilot_hz):
    """200 Hz of stamps (1.25 ms apart on the wall), a 100 Hz loop: with a short cycle every other
    sample is taken (100 Hz of the autopilot's clock); a 6 ms cycle cannot keep the wall's 2.5 ms
    period, and the law runs at 42 Hz of the autopilot's time, which fly says."""
    from heliflight.bridge.loop import TelemetryDrivenScheduler
    from heliflight.commands.fly import loop_behind_autopilot

    clk = FakeClock(0.0)
    tel = SpedUpTelemetry(clk, [0.0003 + k * 0.00125 for k in range(2000)])
    s = TelemetryDrivenScheduler(100.0, tel.sample_time, clk)
    s.start()
    while clk.t < 2.0:
        s.wait_next(tel.service)
        clk.t += work_s
    loop = s.stats.summary()
    assert loop["rate_autopilot_clock_hz"] == pytest.approx(rate_autopilot_hz, rel=0.05)
    why = loop_behind_autopilot(loop)
    assert (why is None) == (rate_autopilot_hz > 80.0)
    if why:
        assert "41.7 Hz of the autopilot's clock, not 100 Hz" in why and "--speedup" in why


def test_loop_statistics_keep_bounded_memory_and_numpys_percentiles():
    """A 30-minute flight at 400 Hz is 720,000 periods: kept as 1 us bins (with each bin's mean), the
    percentiles are numpy's within 1 us, exact for repeated values; stalls beyond 50 ms are kept exactly."""
    from heliflight.bridge.loop import Durations

    rng = np.random.default_rng(1)
    values = np.concatenate((rng.gamma(4.0, 6e-4, 20_000), [0.3, 1.2]))
    d = Durations()
    for v in values:
        d.add(float(v))
    d.add(math.nan)  # skipped
    assert d.count == len(values) and d.mean() == pytest.approx(values.mean(), rel=1e-12)
    for q in (0, 1, 50, 99, 99.99, 100):
        assert d.percentile(q) == pytest.approx(np.percentile(values, q), abs=1e-6)
    const = Durations()
    for _ in range(1000):
        const.add(0.0025)
    assert const.percentile(99) == pytest.approx(0.0025, abs=1e-15)
    size = len(d._n) + len(d._other)
    for v in rng.gamma(4.0, 6e-4, 50_000):
        d.add(float(v))
    assert len(d._n) + len(d._other) == size  # no growth
