"""Latest-value channels: the newest value wins, a slow reader skips, nothing piles up."""
from __future__ import annotations

import asyncio
from typing import AsyncIterator, Generic, TypeVar

T = TypeVar("T")


class Latest(Generic[T]):
    """Holds the newest value; readers wait for a newer one. Loop thread only; from another
    thread use :meth:`publish_threadsafe`."""

    def __init__(self, name: str = ""):
        self.name = name
        self.value: T | None = None
        self.version = 0
        self._waiters: list[asyncio.Future] = []

    def publish(self, value: T) -> None:
        self.value = value
        self.version += 1
        waiters, self._waiters = self._waiters, []
        for w in waiters:
            if not w.done():
                w.set_result(None)

    def publish_threadsafe(self, loop: asyncio.AbstractEventLoop, value: T) -> None:
        try:
            loop.call_soon_threadsafe(self.publish, value)
        except RuntimeError:
            pass  # the loop is closed: nobody is listening any more

    async def next(self, after: int | None = None, timeout: float | None = None) -> T:
        """The first value newer than version ``after`` (default: newer than now);
        TimeoutError after ``timeout`` seconds. (Not ``asyncio.wait_for``: on Python 3.11 it
        swallows a cancellation that comes as the value does, and the cancelled task runs on.)"""
        after = self.version if after is None else after
        async with asyncio.timeout(timeout):
            while self.version <= after:
                fut = asyncio.get_running_loop().create_future()
                self._waiters.append(fut)
                await fut
        return self.value

    async def __aiter__(self) -> AsyncIterator[T]:
        seen = 0
        while True:
            if self.version <= seen:
                await self.next(seen)
            seen = self.version
            yield self.value
