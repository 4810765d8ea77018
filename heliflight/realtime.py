"""Real-time habits shared by the bridge's loop and the SITL's: Python's cyclic garbage collector
runs where the loop chooses (after a cycle's output has gone), never between a sample and its
setpoint."""
from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def collector_in_slack():
    """Python's cyclic garbage collector off its allocation trigger for the block: start-up objects
    are frozen out of it (``gc.freeze``), and the loop runs it itself with ``collect_if_due()``
    after a cycle's setpoint has gone, so a collection never lands between a sample and its
    setpoint. Re-enabled on exit (start-up's objects stay frozen: they live as long as the process)."""
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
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
