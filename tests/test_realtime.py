"""The collector runs where the loop chooses: never on its own allocation trigger inside the block."""
from __future__ import annotations

import gc

from heliflight.realtime import collect_if_due, collector_in_slack


class Node:
    def __init__(self):
        self.me = self  # a reference cycle: only the cyclic collector frees it


def test_no_automatic_collection_in_the_block_and_collect_if_due_catches_up():
    starts = []

    def cb(phase, info):
        if phase == "start":
            starts.append(info["generation"])

    t0 = gc.get_threshold()[0]
    gc.callbacks.append(cb)
    try:
        with collector_in_slack():
            assert not gc.isenabled()
            starts.clear()  # (the block's own collect at entry)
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

    gc.callbacks.append(cb)
    try:
        with collector_in_slack():
            gens.clear()
            for _ in range((t1 + 2) * (t2 + 2)):  # a gen-1 collection every t1 + 2 rounds
                keep = [Node() for _ in range(t0 + 1)]
                del keep
                collect_if_due()
        assert 1 in gens and 2 in gens and gens.count(0) > gens.count(1) > gens.count(2)
    finally:
        gc.callbacks.remove(cb)
