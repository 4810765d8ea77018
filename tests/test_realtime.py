"""The collector runs where the loop chooses: never on its own allocation trigger inside the block."""
from __future__ import annotations

import gc
import subprocess
import sys

import pytest

from heliflight.realtime import collect_if_due, collector_in_slack, set_fifo_priority


class Node:
    def __init__(self):
        self.me = self  # a reference cycle: only the cyclic collector frees it


def test_no_automatic_collection_in_the_block_and_collect_if_due_catches_up():
    starts = []

    def cb(phase, info):
        if phase == "start":
            starts.append(info["generation"])

    t0 = gc.get_threshold()[0]
    gc.collect()  # counts from zero
    gc.callbacks.append(cb)
    try:
        with collector_in_slack():
            assert not gc.isenabled()
            junk = [Node() for _ in range(3 * t0)]
            del junk
            assert starts == []  # far past the threshold, and no collection ran
            assert gc.get_count()[0] > t0
            collect_if_due()
            assert starts == [0] and gc.get_count()[0] < t0
            collect_if_due()  # nothing due now
            assert starts == [0]
        assert gc.isenabled()
    finally:
        gc.callbacks.remove(cb)


def test_older_generations_are_collected_when_their_counts_are_due():
    t0, t1, t2 = gc.get_threshold()
    gens = []

    def cb(phase, info):
        if phase == "start":
            gens.append(info["generation"])

    gc.collect()
    gc.callbacks.append(cb)
    try:
        with collector_in_slack():
            for _ in range((t1 + 2) * (t2 + 2)):  # a gen-1 collection every t1 + 2 rounds
                keep = [Node() for _ in range(t0 + 1)]
                del keep
                collect_if_due()
        assert 1 in gens and 2 in gens and gens.count(0) > gens.count(1) > gens.count(2)
    finally:
        gc.callbacks.remove(cb)


def test_fifo_priority_is_applied_or_refused_with_the_os_reason():
    """In a child process (the test runner keeps its own scheduling): SCHED_FIFO is in force after
    the call, or the OS's refusal comes back as OSError (then ``fly`` exits 2 with its reason)."""
    code = ("import os\nfrom heliflight.realtime import set_fifo_priority\n"
            "try:\n    set_fifo_priority(10)\nexcept OSError as exc:\n    print('refused', exc.strerror or exc)\n"
            "else:\n    print('fifo', os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout.split()
    assert out[:3] == ["fifo", "True", "10"] or out[0] == "refused", out
    with pytest.raises(ValueError):
        set_fifo_priority(0)
