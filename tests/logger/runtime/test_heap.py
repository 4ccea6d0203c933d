"""The node process's collector: between samples, on Python's own schedule."""

from __future__ import annotations

import gc
import weakref

from logger.runtime.heap import IdleCollector


class _Node:
    def __init__(self) -> None:
        self.me = self  # a cycle: only the cyclic collector frees it


def test_the_idle_collector_collects_between_samples_and_only_then() -> None:
    assert gc.isenabled()
    c = IdleCollector(threshold=100)
    try:
        assert not gc.isenabled()  # no collection in the middle of a command
        gc.collect()
        ref = weakref.ref(_Node())
        for _ in range(150):
            _Node()
        assert ref() is not None  # nothing collected it while the "sample" was worked on
        c()  # the sample is through
        assert ref() is None and c.collections == 1
        c()  # below the threshold: nothing to do
        assert c.collections == 1
        for _ in range(9):  # every 10th collection takes generation 1 as well
            for _ in range(150):
                _Node()
            c()
        assert c.collections == 10
    finally:
        c.close()
    assert gc.isenabled()
