"""The runtime turns every unusable input and every crash into a published HOLD, and keeps going."""

from __future__ import annotations

import asyncio

from contracts import FailureEvent, Odometry
from contracts import topics as T
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SystemClock
from shared.runtime import Service, ServiceContext, start_service, stop_service

ODOM = Odometry(robot_id="go2", seq=1, stamp=1.0, x=0.0, y=0.0, theta=0.0, v=0.0, omega=0.0)


class Fragile(Service):
    """A gate whose handler fails on odd sequence numbers and whose loop crashes once."""

    name = "sync"

    def __init__(self) -> None:
        self.seen: list[int] = []
        self.runs = 0

    async def setup(self, ctx: ServiceContext) -> None:
        async def on_odom(msg: Odometry, raw: Message) -> None:
            if msg.seq % 2:
                raise RuntimeError(f"boom on seq {msg.seq}")
            self.seen.append(msg.seq)

        await ctx.subscribe(T.ALL_ODOM, on_odom, model=Odometry)

    async def run(self, ctx: ServiceContext) -> None:
        self.runs += 1
        if self.runs == 1:
            raise ZeroDivisionError("loop bug")
        await asyncio.Event().wait()


async def _stack():
    broker = MemoryBroker()
    events: list[FailureEvent] = []
    monitor = broker.client("monitor")
    await monitor.start()

    async def record(msg: Message) -> None:
        events.append(FailureEvent.from_bytes(msg.payload))

    await monitor.subscribe(T.ALL_EVENTS, record)
    service = Fragile()
    ctx = await start_service(service, bus=broker.client("sync"), clock=SystemClock(), heartbeat=False)
    return broker, monitor, service, ctx, events


async def _until(pred, timeout: float = 3.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout
    while not pred():
        assert asyncio.get_running_loop().time() < deadline, "timed out"
        await asyncio.sleep(0.01)


async def test_garbage_handler_errors_and_a_crashed_loop_are_published_holds_and_the_service_goes_on():
    broker, monitor, service, ctx, events = await _stack()
    try:
        topic = T.odom("go2")
        for payload in (b"\xff\x00garbage", b'{"robot_id": "go2"', ODOM.model_copy(update={"seq": 1}).to_bytes(),
                        b'{"robot_id":"go2","seq":2,"stamp":NaN,"x":0,"y":0,"theta":0,"v":0,"omega":0}'):
            await monitor.publish(topic, payload)
        await monitor.publish(topic, ODOM.model_copy(update={"seq": 4}).to_bytes())
        await _until(lambda: service.seen == [4] and len(events) >= 5)
        reasons = [e.reason for e in events]
        assert reasons.count("invalid_payload") == 3
        assert reasons.count("handler_error") == 1
        assert "run_error" in reasons
        assert all(e.directive == "HOLD" and e.stage == "sync" and e.robots == [] for e in events)
        assert ctx.counters["rejected.invalid_payload"] == 3
        assert ctx.counters["rejected.handler_error"] == 1
        await _until(lambda: service.runs == 2)  # the loop was started again
    finally:
        await stop_service(ctx)
        await monitor.close()


async def test_an_output_too_large_for_the_broker_is_a_published_hold():
    broker = MemoryBroker(max_payload=1000)
    events: list[FailureEvent] = []
    monitor = broker.client("monitor")
    await monitor.start()

    async def record(msg: Message) -> None:
        events.append(FailureEvent.from_bytes(msg.payload))

    await monitor.subscribe(T.ALL_EVENTS, record)
    ctx = await start_service(Service(), bus=broker.client("x"), clock=SystemClock(), heartbeat=False)
    try:
        assert not await ctx.publish(T.SYNCED_FRAME, b"\xff\xd8" + b"\x00" * 2000)
        await _until(lambda: bool(events))
        assert events[0].reason == "payload_too_large"
    finally:
        await stop_service(ctx)
        await monitor.close()
