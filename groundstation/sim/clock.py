"""Simulated time for whole flights: an asyncio event loop whose clock is the simulator's.

The flight code is ordinary asyncio — ``asyncio.sleep``, ``wait_for``, fixed-rate loops read
``loop.time()`` — so giving the loop a virtual clock makes a flight run as fast as the
machine can compute it, without changing a line of flight code (the idea of the ``looptime``
pytest plugin, extended to a simulator and to cflib's threads):

- when every task waits, the loop jumps its clock to the next timer, stepping the attached
  simulators to that instant; it stops early at the next packet a simulator will send on its
  own (a log block), so telemetry arrives at its simulated time;
- before time moves, every in-process link must be *quiet*: each packet handed to cflib has
  been taken by its incoming thread, whose callbacks have run (and handed their values to the
  loop with ``call_soon_threadsafe``) — so a reply is always handled before time moves on;
- while work submitted with ``run_in_executor`` is pending (inference, blocking cflib calls),
  time stands still: that work takes no simulated time; work on an explicit pool (rendering,
  inference) is waited for at once, so its result lands in the same order among the events
  of its instant in every run, which keeps results deterministic;
- :meth:`LockstepLoop.held` runs a section with the clock standing still while cflib's threads
  talk to the simulator (the first connection handshake: its replies are synchronous, so it
  takes no simulated time and every flight takes off at the same instant);
  :meth:`LockstepLoop.realtime` runs one at wall-clock pace (a reconnection, whose outcome
  depends on simulated time passing, e.g. a radio fault ending). Timeouts inside either
  section must be wall-clock ones (``threading.Timer``), as asyncio's timers stand still
  with a held clock.

cflib's own timers (resends every 0.2 s, link pings every 100 ms) run on wall time, which is
harmless: the in-process link never loses a reply, so resends never fire.
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import selectors
import time
from typing import Any, Awaitable, Callable, Iterable

QUIET_TIMEOUT_S = 0.5  # wall seconds to wait for cflib's threads before moving on regardless
SLICE_S = 0.02  # wall seconds the loop blocks while waiting on other threads


class _LockstepSelector(selectors.BaseSelector):
    """Wraps the loop's real selector; a timeout becomes a jump of virtual time."""

    def __init__(self, real: selectors.BaseSelector, loop: "LockstepLoop"):
        self._real = real
        self._loop = loop

    def register(self, fileobj, events, data=None):
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj):
        return self._real.unregister(fileobj)

    def modify(self, fileobj, events, data=None):
        return self._real.modify(fileobj, events, data)

    def get_map(self):
        return self._real.get_map()

    def get_key(self, fileobj):
        return self._real.get_key(fileobj)

    def close(self):
        self._real.close()

    def select(self, timeout=None):
        loop = self._loop
        events = self._real.select(0)
        if events or timeout == 0:
            return events
        if loop.held_depth:
            return self._real.select(SLICE_S)  # only another thread can wake us
        if loop.realtime_depth:
            wait = SLICE_S if timeout is None else min(timeout, SLICE_S)
            t0 = time.monotonic()
            events = self._real.select(wait)
            loop._advance_to(loop._now + (time.monotonic() - t0), stop_early=False)
            return events
        loop._quiesce()
        events = self._real.select(0)
        if events:
            return events
        if timeout is None or loop._pending_jobs:
            return self._real.select(SLICE_S)  # only another thread can wake us
        loop._advance_to(loop._now + timeout, stop_early=True)
        return self._real.select(0)


class LockstepLoop(asyncio.SelectorEventLoop):
    """An event loop on simulated time, driving the simulators attached to it."""

    def __init__(self, start: float = 0.0):
        super().__init__()
        self._now = start
        self._sims: list = []
        self._links: set = set()
        self._pending_jobs = 0
        self.realtime_depth = 0
        self.held_depth = 0
        self._selector = _LockstepSelector(self._selector, self)
        self.wall_started = time.monotonic()

    def time(self) -> float:
        return self._now

    # simulators and links ---------------------------------------------------------
    def attach(self, sim) -> None:
        """Drive ``sim`` from this loop's clock (instead of its real-time thread)."""
        sim.stop_realtime()
        sim.clock = self
        sim.advance_to(self._now)
        self._sims.append(sim)

    def add_link(self, link) -> None:
        self._links.add(link)

    def remove_link(self, link) -> None:
        self._links.discard(link)

    def _quiesce(self) -> None:
        for link in list(self._links):
            link.wait_idle(QUIET_TIMEOUT_S)

    def _advance_to(self, target: float, stop_early: bool) -> None:
        while self._now < target:
            step = target
            if stop_early:
                nxt = min((s.next_event_time() for s in self._sims), default=math.inf)
                if nxt < step:
                    step = max(nxt, self._now + 1e-6)
            for sim in self._sims:
                sim.advance_to(step)
            self._now = step
            # Also at the target: a packet sent at the instant a timer falls due must be
            # handled before it, in every run (it raced the timer).
            self._quiesce()
            if step < target and self._real_events_ready():
                return

    def _real_events_ready(self) -> bool:
        return bool(self._selector._real.select(0))

    def realtime(self):
        """Run the enclosed section at wall-clock pace."""
        return self._deeper("realtime_depth")

    def held(self):
        """Run the enclosed section with the clock standing still."""
        return self._deeper("held_depth")

    @contextlib.contextmanager
    def _deeper(self, depth: str):
        setattr(self, depth, getattr(self, depth) + 1)
        try:
            yield
        finally:
            setattr(self, depth, getattr(self, depth) - 1)

    # executor work holds the clock -------------------------------------------------
    def run_in_executor(self, executor, func, *args):
        if executor is not None and not (self.realtime_depth or self.held_depth):
            # Work on an explicit pool (rendering, inference) runs on its thread while the
            # loop waits for it: its result then lands at the same point among the events of
            # that instant in every run (left to finish whenever its thread did, it raced the
            # control ticks of the same instant). Runs still differ a little: see NOTES.md.
            fut = self.create_future()
            try:
                fut.set_result(executor.submit(func, *args).result())
            except Exception as exc:  # noqa: BLE001 - handed to the awaiting task
                fut.set_exception(exc)
            return fut
        fut = super().run_in_executor(executor, func, *args)
        self._pending_jobs += 1
        fut.add_done_callback(self._job_done)
        return fut

    def _job_done(self, _fut) -> None:
        self._pending_jobs -= 1

    @property
    def speedup(self) -> float:
        """Simulated seconds per wall second since the loop was made."""
        return self._now / max(time.monotonic() - self.wall_started, 1e-9)


def realtime():
    """``with clock.realtime():`` — wall-clock pace on a lockstep loop, a no-op elsewhere."""
    return _section("realtime")


def held():
    """``with clock.held():`` — the clock stands still on a lockstep loop; a no-op elsewhere."""
    return _section("held")


def _section(kind: str):
    loop = asyncio.get_running_loop()
    return getattr(loop, kind)() if isinstance(loop, LockstepLoop) else contextlib.nullcontext()


def run(main: Callable[[], Awaitable[Any]] | Awaitable[Any], sims: Iterable = ()) -> Any:
    """Run a coroutine on simulated time with ``sims`` attached, like ``asyncio.run``."""
    sims = list(sims)

    def factory():
        loop = LockstepLoop()
        for sim in sims:
            loop.attach(sim)
        return loop

    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(main() if callable(main) else main)
