"""A bus client seen through a simulated network link (delay, jitter, loss).

Wraps one robot agent's in-memory bus client: its publications reach the broker after
the uplink's delay (or never), and messages for it arrive after the downlink's delay (or
never). Delays are waited on the simulated clock, so the whole lab stays deterministic.
"""

from __future__ import annotations

import asyncio
import contextlib

from shared.bus import Handler, Message
from shared.bus.memory import MemoryBus
from shared.clock import SimClock
from shared.sim.network import Link


class LinkBus:
    def __init__(self, inner: MemoryBus, clock: SimClock, *, up: Link, down: Link) -> None:
        self.inner = inner
        self.clock = clock
        self.up = up
        self.down = down
        self._tasks: set[asyncio.Task[None]] = set()

    @property
    def connected(self) -> bool:
        return self.inner.connected

    async def start(self) -> None:
        await self.inner.start()

    async def close(self) -> None:
        for t in list(self._tasks):
            t.cancel()
        for t in list(self._tasks):
            with contextlib.suppress(asyncio.CancelledError):
                await t
        await self.inner.close()

    def _later(self, at: float, coro_fn) -> None:
        async def run() -> None:
            await self.clock.sleep_until(at)
            await coro_fn()

        task = asyncio.ensure_future(run())
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def publish(self, topic: str, payload: bytes, *, retain: bool = False, qos: int = 0) -> None:
        at = self.up.deliver_at(self.clock.now())
        if at is None:
            return  # lost on the link, as on a real network; the link counts it
        self._later(at, lambda: self.inner.publish(topic, payload, retain=retain, qos=qos))

    async def subscribe(self, topic_filter: str, handler: Handler, *, qos: int = 0) -> None:
        async def delayed(msg: Message) -> None:
            at = self.down.deliver_at(self.clock.now())
            if at is not None:
                self._later(at, lambda: handler(msg))

        await self.inner.subscribe(topic_filter, delayed, qos=qos)
