"""Timing shared by the speed benchmarks."""

from __future__ import annotations

import time


def best_of(fn, repeats: int) -> float:
    """Wall time (s) of the fastest of ``repeats`` calls of ``fn``: the one least disturbed by
    the rest of the machine."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
