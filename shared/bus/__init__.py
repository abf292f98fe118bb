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
    """`size` is the whole PUBLISH packet's, as the broker counts it (`limit`)."""

    def __init__(self, topic: str, size: int, limit: int) -> None:
        super().__init__(f"publish packet for {topic!r} is {size} bytes, over the broker's {limit}-byte packet limit")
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


#: Bytes a client may add to a PUBLISH packet beyond topic and payload, counted on top
#: of them: packet identifier (QoS > 0) and the MQTT v5 properties.
PUBLISH_OVERHEAD_RESERVE = 2 + 64


def _varint_len(n: int) -> int:
    return 1 if n < 128 else 2 if n < 16_384 else 3 if n < 2_097_152 else 4


def publish_packet_size(topic: str, payload: bytes) -> int:
    """Upper bound of the size of the MQTT v5 PUBLISH packet carrying `payload` on `topic`.

    Brokers limit the whole packet (Mosquitto's `max_packet_size`), not the payload: fixed
    header (1 byte + the remaining-length varint), topic (2-byte length + UTF-8), packet
    identifier and properties (`PUBLISH_OVERHEAD_RESERVE`), then the payload. A client
    that checked only the payload would be disconnected by the broker for a packet a few
    bytes over the limit.
    """
    remaining = 2 + len(topic.encode("utf-8")) + PUBLISH_OVERHEAD_RESERVE + len(payload)
    return 1 + _varint_len(remaining) + remaining


def check_size(topic: str, payload: bytes, limit: int) -> None:
    """Refuse, before sending, a publish whose packet the broker (limit: its packet size
    limit) would refuse by dropping the connection."""
    size = publish_packet_size(topic, payload)
    if size > limit:
        raise PayloadTooLarge(topic, size, limit)


__all__ = [
    "Bus",
    "BusError",
    "Handler",
    "Message",
    "NotConnected",
    "PayloadTooLarge",
    "Will",
    "check_size",
    "publish_packet_size",
]
