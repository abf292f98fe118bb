"""The message bus every service and agent talks to.

Two implementations share one interface: `MqttBus` (aiomqtt, MQTT v5; the only module
that imports an MQTT client library on the server side) and `MemoryBus` (in-process, same
topic-wildcard semantics, for single-process runs, the simulated lab and fast tests).

Exceptions::

    BusError
    ├── NotConnected       publish while the broker is unreachable
    └── PayloadTooLarge    client-side size check refused a payload
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class Message:
    topic: str
    payload: bytes
    retain: bool = False


Handler = Callable[[Message], Awaitable[None]]


@dataclass(frozen=True)
class Will:
    """Last Will: published by the broker when a client vanishes without disconnecting."""

    topic: str
    payload: bytes
    retain: bool = True


class BusError(RuntimeError):
    """Base of bus failures."""


class NotConnected(BusError):
    def __init__(self, topic: str) -> None:
        super().__init__(f"not connected to the broker; cannot publish {topic!r}")
        self.topic = topic


class PayloadTooLarge(BusError):
    def __init__(self, topic: str, size: int, limit: int) -> None:
        super().__init__(f"payload for {topic!r} is {size} bytes, over the {limit}-byte limit")
        self.topic = topic
        self.size = size
        self.limit = limit


class Bus(Protocol):
    """Publish/subscribe. Handlers of one subscription run one at a time, in order."""

    async def start(self) -> None: ...

    async def close(self) -> None: ...

    async def publish(self, topic: str, payload: bytes, *, retain: bool = False, qos: int = 0) -> None: ...

    async def subscribe(self, topic_filter: str, handler: Handler, *, qos: int = 0) -> None: ...

    @property
    def connected(self) -> bool: ...


def check_size(topic: str, payload: bytes, limit: int) -> None:
    if len(payload) > limit:
        raise PayloadTooLarge(topic, len(payload), limit)


__all__ = [
    "Bus",
    "BusError",
    "Handler",
    "Message",
    "NotConnected",
    "PayloadTooLarge",
    "Will",
    "check_size",
]
