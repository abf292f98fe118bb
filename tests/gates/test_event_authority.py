"""A failure event speaks only for the stage whose topic it came on: the broker ACL lets
each service write only its own `reachgate/events/<stage>`, and the receivers refuse a
payload that claims another stage."""

from __future__ import annotations

from contracts import CommandPacket, FailureEvent
from contracts import topics as T
from services.command.service import CommandService
from services.settings import Settings
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import start_service, stop_service


async def test_an_event_claiming_another_stage_than_its_topic_is_refused():
    clock = SimClock(start=10.0)
    broker = MemoryBroker()
    ctx = await start_service(CommandService(Settings()), bus=broker.client("command"), clock=clock, heartbeat=False)
    probe = broker.client("probe")
    await probe.start()
    sent: list[CommandPacket] = []

    async def record(msg):  # type: ignore[no-untyped-def]
        sent.append(CommandPacket.from_bytes(msg.payload))

    await probe.subscribe(T.ALL_COMMANDS, record)
    try:
        forged = FailureEvent(stage="reach", reason="forged", stamp=10.0, robots=["go2"])
        await probe.publish(T.events("scene"), forged.to_bytes())  # the scene account's topic
        await broker.settle()
        assert sent == [] and ctx.counters["rejected.event_stage_mismatch"] == 1
        genuine = FailureEvent(stage="scene", reason="schema_invalid", stamp=10.0, robots=["go2"])
        await probe.publish(T.events("scene"), genuine.to_bytes())
        await broker.settle()
        assert [p.reason for p in sent] == ["scene:schema_invalid"]
    finally:
        await stop_service(ctx)
        await probe.close()


def test_stage_of_reads_only_event_topics():
    assert T.stage_of(T.events("sync")) == "sync"
    assert T.stage_of(T.command("go2")) is None
    assert T.stage_of("reachgate/events/sync/extra") is None
