"""The one clock every service and agent reads.

No service calls `time.time()` or `asyncio.sleep()` directly: they take a `Clock`. The
deployment uses `SystemClock`; the simulated lab and replays use `SimClock`, which a
driver advances, so the same service code runs faster than real time and
deterministically (timers fire in deadline order, ties in the order they were set).

Two readings: `now()` is the deployment's wall clock, which stamps and checks messages
(DESIGN rule 9) and may be stepped (chrony `makestep`, `date -s`, an RTC fix at boot);
`monotonic()` never steps and measures how long something has lasted, so a deadline
that must hold whatever the wall clock does (the robot agent's watchdog, DESIGN rule 6)
and a periodic loop keep time on it. A simulated clock never steps: its monotonic
reading is its own time, so simulated runs decide exactly as they did on one reading.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import time
from collections.abc import Awaitable
from typing import Protocol, TypeVar, runtime_checkable

T = TypeVar("T")


@runtime_checkable
class Clock(Protocol):
    def now(self) -> float:
        """Seconds on the deployment clock (wall time; may be stepped)."""
        ...

    def monotonic(self) -> float:
        """Seconds on a clock that never steps (its origin means nothing)."""
        ...

    async def sleep(self, seconds: float) -> None: ...

    async def sleep_until(self, t: float) -> None:
        """Until `now()` reaches `t`: a wall clock stepped back while asleep lengthens the
        sleep by the step. Periodic loops use `sleep_until_monotonic`."""
        ...

    async def sleep_until_monotonic(self, t: float) -> None:
        """Until `monotonic()` reaches `t`."""
        ...


class SystemClock:
    """Wall-clock time (epoch seconds) and asyncio sleeps."""

    def now(self) -> float:
        return time.time()

    def monotonic(self) -> float:
        return time.monotonic()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))

    async def sleep_until(self, t: float) -> None:
        await asyncio.sleep(max(0.0, t - time.time()))

    async def sleep_until_monotonic(self, t: float) -> None:
        # asyncio's timers run on time.monotonic() too: a relative sleep cannot oversleep.
        await asyncio.sleep(max(0.0, t - time.monotonic()))


class SimClock:
    """Simulated time. `advance_to` wakes the sleepers whose deadline has come."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self._timers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._seq = itertools.count()

    def now(self) -> float:
        return self._now

    def monotonic(self) -> float:
        # Simulated time never steps: one reading serves both.
        return self._now

    async def sleep(self, seconds: float) -> None:
        await self.sleep_until(self._now + max(0.0, seconds))

    async def sleep_until_monotonic(self, t: float) -> None:
        await self.sleep_until(t)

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

    def monotonic(self) -> float:
        # The same transform of the base's monotonic reading: over a SimClock, bit for bit
        # `now()` (the simulated lab decides exactly as on one reading); over a stepping
        # base, it does not step with it.
        return self.offset + self.rate * self.base.monotonic()

    def to_base(self, t: float) -> float:
        return (t - self.offset) / self.rate

    async def sleep(self, seconds: float) -> None:
        await self.base.sleep(max(0.0, seconds) / self.rate)

    async def sleep_until(self, t: float) -> None:
        # Wake a nanosecond late rather than a rounding error early: a sleeper that wakes
        # with now() still below t would sleep until t again without time moving.
        await self.base.sleep_until(self.to_base(t) + 1e-9)

    async def sleep_until_monotonic(self, t: float) -> None:
        await self.base.sleep_until_monotonic(self.to_base(t) + 1e-9)


async def within(clock: Clock, work: Awaitable[T], seconds: float) -> T:
    """`work`'s result if it completes within `seconds` on `clock`; else it is cancelled
    and TimeoutError raised. The deadline is on the service clock, so a model call in
    the simulated lab times out in simulated time exactly as a real one does in real time."""
    task = asyncio.ensure_future(work)
    deadline = asyncio.ensure_future(clock.sleep(seconds))
    try:
        await asyncio.wait({task, deadline}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        deadline.cancel()
        if not task.done():
            task.cancel()
    if not task.done() or task.cancelled():
        raise TimeoutError(f"not done within {seconds:.3f} s")
    return task.result()
