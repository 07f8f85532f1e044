"""Benchmarks: ``groundstation bench …`` (link, perception, planner, render)."""
from __future__ import annotations

import time


def rate(step, seconds: float, warmup: int = 10) -> float:
    """Calls per second of ``step(n)`` over about ``seconds`` (after ``warmup`` calls; at
    least 10 timed calls)."""
    for n in range(warmup):
        step(n)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or n < 10:
        step(n)
        n += 1
    return n / (time.perf_counter() - t0)
