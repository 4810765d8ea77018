"""Fixed-rate scheduler on an injected clock: absolute deadlines, overruns, lockstep ticks."""
from __future__ import annotations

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
