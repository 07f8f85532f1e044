"""Closed-loop evaluations of the whole stack in the simulator."""
from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import multiprocessing
import os
import signal
from typing import Callable, Iterable

from ..errors import InterruptedFlight


def fly_all(fly: Callable, items: Iterable, jobs: int, init: Callable, initargs: tuple,
            on_done: Callable) -> None:
    """``on_done(fly(item))`` for each item in order, in this process (``jobs`` ≤ 1) or in
    ``jobs`` fresh processes each set up by ``init(*initargs)``. An exception from a flight
    stops the rest (``Executor.map`` cancels what has not started): among them a flight
    stopped by Ctrl-C or SIGTERM, which lands and must end the evaluation, not only itself
    (``stop_if_interrupted``).

    With workers: Ctrl-C in a terminal reaches them by itself (the whole process group gets
    it); a SIGTERM sent to this process alone (``kill PID``) is passed on to them, so that
    their flights land and they end instead of flying on as orphans. Either way the items
    already handed to a worker but not begun are skipped (``_STOP``). A worker holds a
    SIGTERM that comes between its flights, or while one is being set up, for its next
    flight, which takes it without taking off (``mission.hold_sigterm_between_flights``)."""
    if jobs <= 1:
        init(*initargs)
        for item in items:
            on_done(fly(item))
        return
    ctx = multiprocessing.get_context("spawn")  # MuJoCo's GL contexts and torch want fresh ones
    stop = ctx.Event()
    with concurrent.futures.ProcessPoolExecutor(jobs, ctx, _start_worker,
                                                (stop, init, *initargs)) as pool, \
            _passing_on(signal.SIGTERM, stop) as stopped:
        try:
            for outcome in pool.map(functools.partial(_unless_stopped, fly), items):
                on_done(outcome)
        except concurrent.futures.process.BrokenProcessPool:
            if stopped:  # a worker that died of the signal all the same
                raise InterruptedFlight("stopped by SIGTERM; the flights in progress landed",
                                        exit_code=143) from None
            raise
        except BaseException:
            stop.set()  # the queued items are skipped; the flights in progress land
            raise


_STOP = None  # in a worker: the run's stop event


def _start_worker(stop, init: Callable, *initargs) -> None:
    global _STOP
    from ..mission import hold_sigterm_between_flights
    _STOP = stop
    hold_sigterm_between_flights()
    init(*initargs)


def _unless_stopped(fly: Callable, item):
    if _STOP is not None and _STOP.is_set():
        raise InterruptedFlight("the run was stopped before this flight began", exit_code=143)
    return fly(item)


@contextlib.contextmanager
def _passing_on(sig: int, stop):
    """While inside: ``sig`` sent to this process sets ``stop`` and goes on to the worker
    processes (it does not end this one); yields a list that holds the signal once one
    came."""
    came: list[int] = []

    def pass_on(signum, _frame):
        came.append(signum)
        stop.set()
        for child in multiprocessing.active_children():
            with contextlib.suppress(ProcessLookupError):
                os.kill(child.pid, signum)

    try:
        previous = signal.signal(sig, pass_on)
    except ValueError:  # not the main thread: nothing to pass on
        yield came
        return
    try:
        yield came
    finally:
        signal.signal(sig, previous)


def stop_if_interrupted(error) -> None:
    """Raise ``error`` when it says the flight was stopped by the user (see ``fly_all``)."""
    if isinstance(error, InterruptedFlight):
        raise error
