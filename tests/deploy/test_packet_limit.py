"""The clients' size check is the broker's packet limit, header included."""

from __future__ import annotations

import asyncio
import re
from pathlib import Path

import pytest

from services.settings import Settings
from shared.bus import PayloadTooLarge, publish_packet_size
from shared.bus.mqtt import MqttBus

ROOT = Path(__file__).resolve().parents[2]
TOPIC = "reachgate/robots/go2/camera"


@pytest.mark.parametrize("conf", ["dev.conf", "production.conf"])
def test_the_configured_limit_is_the_brokers_max_packet_size(conf):
    text = (ROOT / "mosquitto" / conf).read_text()
    limit = int(re.search(r"^max_packet_size\s+(\d+)", text, re.M).group(1))  # type: ignore[union-attr]
    assert Settings().max_payload == limit


def test_the_packet_size_counts_fixed_header_topic_and_properties():
    assert publish_packet_size(TOPIC, b"x" * 100) > 100 + len(TOPIC) + 2
    assert publish_packet_size(TOPIC, b"") < 200


@pytest.mark.mqtt
async def test_a_payload_just_under_the_limit_is_refused_by_the_client_not_by_the_broker_dropping_it(broker):
    limit = Settings().max_payload
    bus = MqttBus(url=broker.url, client_id="packet-limit", max_payload=limit)
    got: list[int] = []

    async def on_msg(msg):
        got.append(len(msg.payload))

    await bus.subscribe(TOPIC, on_msg)
    await bus.start()
    try:
        await bus.wait_connected(5.0)
        # Under the limit as a payload, over it as a packet: the broker would disconnect.
        with pytest.raises(PayloadTooLarge):
            await bus.publish(TOPIC, b"\x00" * (limit - 8))
        fits = limit - publish_packet_size(TOPIC, b"")
        while publish_packet_size(TOPIC, b"\x01" * fits) > limit:
            fits -= 1
        await bus.publish(TOPIC, b"\x01" * fits)
        for _ in range(200):
            if got:
                break
            await asyncio.sleep(0.02)
        assert got == [fits]
        assert bus.connected and bus.reconnects == 0
    finally:
        await bus.close()
