"""The one clock every service and agent reads.

No service calls `time.time()` or `asyncio.sleep()` directly: they take a `Clock`. The
deployment uses `SystemClock`; the simulated lab and replays use `SimClock`, which a
driver advances, so the same service code runs faster than real time and
deterministically (timers fire in deadline order, ties in the order they were set).
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    def now(self) -> float:
        """Seconds on the deployment clock."""
        ...

    async def sleep(self, seconds: float) -> None: ...

    async def sleep_until(self, t: float) -> None: ...


class SystemClock:
    """Wall-clock time (epoch seconds) and asyncio sleeps."""

    def now(self) -> float:
        return time.time()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))

    async def sleep_until(self, t: float) -> None:
        await asyncio.sleep(max(0.0, t - time.time()))


class SimClock:
    """Simulated time. `advance_to` wakes the sleepers whose deadline has come."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self._timers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._seq = itertools.count()

    def now(self) -> float:
        return self._now

    async def sleep(self, seconds: float) -> None:
        await self.sleep_until(self._now + max(0.0, seconds))

    async def sleep_until(self, t: float) -> None:
        if t <= self._now:
            await asyncio.sleep(0)
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        heapq.heappush(self._timers, (t, next(self._seq), fut))
        await fut

    def next_deadline(self) -> float | None:
        while self._timers and self._timers[0][2].done():  # cancelled sleepers
            heapq.heappop(self._timers)
        return self._timers[0][0] if self._timers else None

    def advance_to(self, t: float) -> int:
        """Move time forward to `t` and wake every sleeper due by then; returns how many."""
        if t < self._now:
            raise ValueError(f"time cannot go backwards: now={self._now}, requested {t}")
        self._now = t
        woken = 0
        while self._timers and self._timers[0][0] <= t:
            _, _, fut = heapq.heappop(self._timers)
            if not fut.done():
                fut.set_result(None)
                woken += 1
        return woken


class OffsetClock:
    """A robot's own clock over a base clock: t_robot = offset + (1 + drift)·t_base.

    For the simulated lab (each robot's clock offset and drift from the scenario) and for
    tests of DESIGN rule 9: an agent on this clock stamps telemetry and checks freshness
    in its own time, as a robot whose clock is not the server's does.
    """

    def __init__(self, base: Clock, *, offset: float = 0.0, drift: float = 0.0) -> None:
        if not -0.01 < drift < 0.01:
            raise ValueError(f"drift: expected a rate below 1 % (1e4 ppm), got {drift}")
        self.base = base
        self.offset = float(offset)
        self.rate = 1.0 + float(drift)

    def now(self) -> float:
        return self.offset + self.rate * self.base.now()

    def to_base(self, t: float) -> float:
        return (t - self.offset) / self.rate

    async def sleep(self, seconds: float) -> None:
        await self.base.sleep(max(0.0, seconds) / self.rate)

    async def sleep_until(self, t: float) -> None:
        # Wake a nanosecond late rather than a rounding error early: a sleeper that wakes
        # with now() still below t would sleep until t again without time moving.
        await self.base.sleep_until(self.to_base(t) + 1e-9)
