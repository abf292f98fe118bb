"""In-memory bus: MQTT topic semantics inside one process.

One `MemoryBroker` plays the broker; each service gets its own `MemoryBus` client from
it (`broker.client(name)`), so wills, retained messages and per-client ordering behave as
they do with Mosquitto. Shared subscriptions (`$share/<group>/<filter>`, MQTT v5 §4.8.2)
too: each matching message goes to exactly one subscriber of the group, in turn
(round-robin, as Mosquitto does), a disconnected subscriber gets none, and retained
messages are not sent on a shared subscription. The broker counts deliveries in flight; the simulated-time driver
waits for that count to reach zero before advancing the clock (see `settle`).
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass, field

from contracts.topics import matches, share_group
from shared.bus import BusError, Handler, Message, NotConnected, Will, check_size


@dataclass
class _Subscription:
    topic_filter: str
    handler: Handler
    queue: asyncio.Queue[Message] = field(default_factory=asyncio.Queue)
    task: asyncio.Task[None] | None = None


class MemoryBroker:
    def __init__(self, *, max_payload: int = 4 * 1024 * 1024) -> None:
        self.max_payload = max_payload
        self._clients: list[MemoryBus] = []
        self._retained: dict[str, Message] = {}
        self.inflight = 0
        self.delivered = 0
        self.handler_errors = 0
        self._turn: dict[tuple[str, str], int] = {}  # next subscriber of each shared group

    def client(self, name: str, *, will: Will | None = None) -> MemoryBus:
        bus = MemoryBus(self, name, will=will)
        self._clients.append(bus)
        return bus

    def _route(self, msg: Message) -> None:
        if msg.retain:
            if msg.payload:
                self._retained[msg.topic] = msg
            else:
                self._retained.pop(msg.topic, None)
        shared: dict[tuple[str, str], list[tuple[MemoryBus, _Subscription]]] = {}
        for c in self._clients:
            if c.connected:
                c._offer(msg)
                for sub in c._subs:
                    group = share_group(sub.topic_filter)
                    if group is not None and matches(sub.topic_filter, msg.topic):
                        shared.setdefault((group, sub.topic_filter), []).append((c, sub))
        for key, members in shared.items():
            turn = self._turn.get(key, 0)
            client, sub = members[turn % len(members)]
            self._turn[key] = turn + 1
            client._enqueue(sub, msg)

    def _retained_for(self, topic_filter: str) -> list[Message]:
        return [m for t, m in self._retained.items() if matches(topic_filter, t)]

    async def settle(self, *, max_rounds: int = 10_000) -> None:
        """Return once no delivery is in flight and the event loop has nothing ready.

        Used only with simulated time: every task is then blocked on the clock or on an
        empty queue, so advancing the clock is the next thing that can happen.
        """
        loop = asyncio.get_running_loop()
        quiet = 0
        for _ in range(max_rounds):
            await asyncio.sleep(0)
            ready = len(getattr(loop, "_ready", ()))
            if self.inflight == 0 and ready == 0:
                quiet += 1
                if quiet >= 2:
                    return
            else:
                quiet = 0
        raise BusError(f"bus did not settle after {max_rounds} rounds ({self.inflight} in flight)")


class MemoryBus:
    """One client of a MemoryBroker."""

    def __init__(self, broker: MemoryBroker, name: str, *, will: Will | None = None) -> None:
        self._broker = broker
        self.name = name
        self._will = will
        self._subs: list[_Subscription] = []
        self._connected = False

    @property
    def connected(self) -> bool:
        return self._connected

    async def start(self) -> None:
        self._connected = True

    async def close(self) -> None:
        """Clean disconnect: the will is not sent."""
        await self._stop(send_will=False)

    async def kill(self) -> None:
        """Vanish without disconnecting (as a crashed process would): the will is sent."""
        await self._stop(send_will=True)

    async def _stop(self, *, send_will: bool) -> None:
        if not self._connected:
            return
        self._connected = False
        for s in self._subs:
            if s.task is not None:
                s.task.cancel()
            while not s.queue.empty():
                s.queue.get_nowait()
                self._broker.inflight -= 1
        for s in self._subs:
            if s.task is not None:
                with contextlib.suppress(asyncio.CancelledError):
                    await s.task
                s.task = None
        if send_will and self._will is not None:
            self._broker._route(Message(self._will.topic, self._will.payload, self._will.retain))

    async def publish(self, topic: str, payload: bytes, *, retain: bool = False, qos: int = 0) -> None:
        if not self._connected:
            raise NotConnected(topic)
        check_size(topic, payload, self._broker.max_payload)
        self._broker._route(Message(topic, bytes(payload), retain))

    async def subscribe(self, topic_filter: str, handler: Handler, *, qos: int = 0) -> None:
        sub = _Subscription(topic_filter, handler)
        self._subs.append(sub)
        sub.task = asyncio.create_task(self._dispatch(sub), name=f"memorybus[{self.name}]{topic_filter}")
        if share_group(topic_filter) is None:  # retained messages never go to a shared subscription
            for m in self._broker._retained_for(topic_filter):
                self._enqueue(sub, m)

    def _offer(self, msg: Message) -> None:
        """Deliver to this client's ordinary subscriptions (the broker picks one member of
        each shared group itself)."""
        for s in self._subs:
            if share_group(s.topic_filter) is None and matches(s.topic_filter, msg.topic):
                self._enqueue(s, msg)

    def _enqueue(self, sub: _Subscription, msg: Message) -> None:
        self._broker.inflight += 1
        sub.queue.put_nowait(msg)

    async def _dispatch(self, sub: _Subscription) -> None:
        while True:
            msg = await sub.queue.get()
            try:
                await sub.handler(msg)
            except asyncio.CancelledError:
                self._broker.inflight -= 1
                raise
            except Exception:  # noqa: BLE001 - handlers own their errors; count what escapes
                self._broker.handler_errors += 1
            self._broker.inflight -= 1
            self._broker.delivered += 1
