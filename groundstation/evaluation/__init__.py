"""Closed-loop evaluations of the whole stack in the simulator."""
from __future__ import annotations

import concurrent.futures
import multiprocessing
from typing import Callable, Iterable

from ..errors import InterruptedFlight


def fly_all(fly: Callable, items: Iterable, jobs: int, init: Callable, initargs: tuple,
            on_done: Callable) -> None:
    """``on_done(fly(item))`` for each item in order, in this process (``jobs`` ≤ 1) or in
    ``jobs`` fresh processes each set up by ``init(*initargs)``. An exception from a flight
    stops the rest (``Executor.map`` cancels what has not started): among them a flight
    stopped by Ctrl-C or SIGTERM, which lands and must end the evaluation, not only itself
    (``stop_if_interrupted``)."""
    if jobs <= 1:
        init(*initargs)
        for item in items:
            on_done(fly(item))
        return
    ctx = multiprocessing.get_context("spawn")  # MuJoCo's GL contexts and torch want fresh ones
    with concurrent.futures.ProcessPoolExecutor(jobs, ctx, init, initargs) as pool:
        for outcome in pool.map(fly, items):
            on_done(outcome)


def stop_if_interrupted(error) -> None:
    """Raise ``error`` when it says the flight was stopped by the user (see ``fly_all``)."""
    if isinstance(error, InterruptedFlight):
        raise error
