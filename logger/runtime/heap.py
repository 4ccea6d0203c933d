"""The garbage collector in a long-running node process."""

from __future__ import annotations

import gc


def freeze_startup_heap() -> None:
    """Collect once, then keep what start-up made (modules, configuration,
    sessions, the controller's tables) out of the cyclic collector's sight
    (``gc.freeze``): its full collections then walk only what the node makes
    while it runs, so they pause the loop for less time."""
    gc.collect()
    gc.freeze()


class IdleCollector:
    """The cyclic collector run when the node has done its work for a sample
    (the valve command is out) rather than whenever an allocation trips it,
    which may be in the middle of the next command. Generation 0 at Python's
    own threshold, every 10th time generation 1, every 100th time all three:
    Python's own schedule, moved off the latency path. For a process of its
    own (it turns the automatic collector off for the whole process); while
    no sample comes nothing is collected, and the node's other threads (its
    main thread waiting for the stop) make next to nothing to collect."""

    def __init__(self, threshold: int | None = None) -> None:
        self.threshold = threshold or gc.get_threshold()[0] or 700
        self.collections = 0
        gc.disable()

    def __call__(self) -> None:
        if gc.get_count()[0] < self.threshold:
            return
        self.collections += 1
        n = self.collections
        gc.collect(2 if n % 100 == 0 else 1 if n % 10 == 0 else 0)

    def close(self) -> None:
        gc.enable()
