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
