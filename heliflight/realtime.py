"""Real-time habits shared by the bridge's loop and the SITL's: Python's cyclic garbage collector
runs where the loop chooses (after a cycle's output has gone), never between a sample and its
setpoint; the loop's thread may run under SCHED_FIFO, as ArduPilot's Linux HAL runs its loops."""
from __future__ import annotations

import contextlib
import gc
import os

FIFO_PRIORITY_RANGE = (1, 99)


def set_fifo_priority(priority: int) -> None:
    """Run the calling thread (and the threads it starts) under SCHED_FIFO at ``priority``, so
    ordinary processes on its core cannot delay a cycle (Linux; ArduPilot's Linux HAL does this
    for its loop threads). Raises OSError with the OS's reason (no CAP_SYS_NICE / rtprio limit)."""
    lo, hi = FIFO_PRIORITY_RANGE
    if not lo <= int(priority) <= hi:
        raise ValueError(f"SCHED_FIFO priority must be in [{lo}, {hi}], got {priority}")
    if not hasattr(os, "sched_setscheduler"):
        raise OSError("SCHED_FIFO is not available on this OS")
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))


def freeze_startup_objects() -> None:
    """Collect once and move every object alive now out of the collector's reach (``gc.freeze``):
    later collections scan only what the flight makes. Call it before the stream starts, while a
    pause (tens of ms with compiled laws loaded) still costs nothing."""
    gc.collect()
    gc.freeze()


@contextlib.contextmanager
def collector_in_slack():
    """Python's cyclic garbage collector off its allocation trigger for the block: the loop runs
    it itself with ``collect_if_due()`` after a cycle's setpoint has gone, so a collection never
    lands between a sample and its setpoint. Re-enabled on exit if it was enabled."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def collect_if_due() -> None:
    """The collection CPython's own trigger would have run by now: the oldest generation whose
    count is over its threshold (``gc.get_threshold()``), once the youngest is."""
    t0, t1, t2 = gc.get_threshold()
    c0, c1, c2 = gc.get_count()
    if t0 and c0 > t0:
        gc.collect(2 if c2 > t2 else 1 if c1 > t1 else 0)
