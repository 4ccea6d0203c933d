"""Shared bits of the benchmark scripts: argument parsing and output."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from typing import Any


def parse(description: str) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--json", action="store_true", help="print one JSON object of figures")
    ap.add_argument("--quick", action="store_true", help="smaller runs that end within 30 s")
    return ap.parse_args()


def median_time_s(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> float:
    """Median wall time of ``fn`` over ``repeats`` runs, after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def report(title: str, rows: list[tuple[str, float, str, str]], as_json: bool) -> None:
    """rows: (figure name with unit, value, target text, verdict)."""
    if as_json:
        print(json.dumps({name: value for name, value, _t, _v in rows}))
        return
    print(title)
    w = max(len(r[0]) for r in rows)
    print(f"  {'figure'.ljust(w)}  {'value':>14}  {'target':<14} result")
    for name, value, target, verdict in rows:
        print(f"  {name.ljust(w)}  {value:>14.3f}  {target:<14} {verdict}")
