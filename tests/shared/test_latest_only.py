"""Latest-only mailboxes (`ServiceContext.subscribe(..., latest_only=True)`), on the
in-memory bus and on a real Mosquitto.

Where only the newest message matters (synced packets at the reach gate, frames at the
scene gate) a slow handler must not work through a backlog: it runs on the newest
message, every message it skipped is counted, the newest is never lost and the order
is kept; a bad message is refused on its own, as on any subscription.
"""

from __future__ import annotations

import asyncio
import itertools
from typing import Any

import pytest

from contracts import FailureEvent, Odometry
from contracts import topics as T
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.bus.mqtt import MqttBus
from shared.clock import SystemClock
from shared.runtime import Service, ServiceContext, mailbox_name, start_service, stop_service

_ids = itertools.count()
N = 200


def _odom(seq: int, robot: str = "go2") -> bytes:
    return Odometry(robot_id=robot, seq=seq, stamp=1.0 + seq, x=0.0, y=0.0, theta=0.0, v=0.0, omega=0.0).to_bytes()


class Slow(Service):
    """Takes 50 ms per message; fails on the seq numbers in `fail_on`."""

    name = "reach"

    def __init__(self, fail_on: tuple[int, ...] = ()) -> None:
        self.seen: list[int] = []
        self.by_robot: list[tuple[str, int]] = []
        self.fail_on = fail_on

    async def setup(self, ctx: ServiceContext) -> None:
        async def on_odom(msg: Odometry, raw: Message) -> None:
            await asyncio.sleep(0.05)
            if msg.seq in self.fail_on:
                raise RuntimeError(f"boom on seq {msg.seq}")
            self.seen.append(msg.seq)
            self.by_robot.append((msg.robot_id, msg.seq))

        await ctx.subscribe(T.ALL_ODOM, on_odom, model=Odometry, latest_only=True)


@pytest.fixture(params=["memory", pytest.param("mqtt", marks=pytest.mark.mqtt)])
def buses(request: pytest.FixtureRequest) -> Any:
    if request.param == "memory":
        broker = MemoryBroker()
        return lambda name: broker.client(name)
    url = request.getfixturevalue("broker").url
    tag = f"latest{next(_ids)}"
    return lambda name: MqttBus(url=url, client_id=f"{tag}-{name}", backoff_max=0.5)


async def _until(pred, timeout: float = 10.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout
    while not pred():
        assert asyncio.get_running_loop().time() < deadline, "timed out"
        await asyncio.sleep(0.01)


async def _start(buses: Any, service: Slow) -> tuple[Any, ServiceContext, list[FailureEvent]]:
    pub = buses("pub")
    await pub.start()
    events: list[FailureEvent] = []

    async def record(msg: Message) -> None:
        events.append(FailureEvent.from_bytes(msg.payload))

    await pub.subscribe(T.ALL_EVENTS, record)
    ctx = await start_service(service, bus=buses("svc"), clock=SystemClock(), heartbeat=False)
    if isinstance(pub, MqttBus):
        await pub.wait_connected(5.0)
        await ctx.bus.wait_connected(5.0)  # type: ignore[attr-defined]
        await asyncio.sleep(0.2)  # the subscriptions are in place at the broker
    return pub, ctx, events


def test_the_mailbox_counter_is_named_after_the_topic():
    assert mailbox_name(T.SYNCED) == "pipeline.synced"
    assert mailbox_name(T.shared("scene", T.SYNCED_FRAME)) == "pipeline.frame"
    assert mailbox_name(T.ALL_ODOM) == "robots.odom"


async def test_a_slow_handler_sees_the_newest_of_a_burst_and_counts_what_it_skipped(buses):
    service = Slow()
    pub, ctx, _ = await _start(buses, service)
    try:
        for seq in range(N):
            await pub.publish(T.odom("go2"), _odom(seq))
        await _until(lambda: service.seen and service.seen[-1] == N - 1)
        await asyncio.sleep(0.2)
        assert service.seen[-1] == N - 1  # the newest is never dropped
        assert service.seen == sorted(set(service.seen))  # nor reordered
        assert len(service.seen) < N // 4
        assert ctx.counters["dropped.superseded.robots.odom"] == N - len(service.seen)
        # A message arriving while the handler runs is handled right after it.
        await pub.publish(T.odom("go2"), _odom(N))
        await _until(lambda: service.seen[-1] == N)
    finally:
        await stop_service(ctx)
        await pub.close()


async def test_a_bad_message_is_refused_on_its_own_and_the_mailbox_goes_on(buses):
    service = Slow(fail_on=(3,))
    pub, ctx, events = await _start(buses, service)
    try:
        await pub.publish(T.odom("go2"), _odom(3))  # the handler fails on it
        await _until(lambda: ctx.counters["rejected.handler_error"] == 1)
        await pub.publish(T.odom("go2"), b"\xff not json")  # the newest, and invalid
        await _until(lambda: ctx.counters["rejected.invalid_payload"] == 1)
        await pub.publish(T.odom("go2"), _odom(4))
        await _until(lambda: service.seen == [4])
        await _until(lambda: {e.reason for e in events} >= {"handler_error", "invalid_payload"})
        assert all(e.directive == "HOLD" for e in events)
    finally:
        await stop_service(ctx)
        await pub.close()


async def test_on_a_wildcard_each_topic_keeps_its_newest_and_arrival_order_is_kept(buses):
    """One robot's burst cannot push another robot's message out of the mailbox."""
    service = Slow()
    pub, ctx, _ = await _start(buses, service)
    try:
        for seq in range(N):
            await pub.publish(T.odom("go2"), _odom(seq))
            if seq == N // 2:
                await pub.publish(T.odom("svea"), _odom(7, "svea"))
        await _until(lambda: ("go2", N - 1) in service.by_robot)
        assert ("svea", 7) in service.by_robot
        go2 = [s for r, s in service.by_robot if r == "go2"]
        assert go2 == sorted(set(go2)) and len(go2) < N // 4
        # Taken in the order the delivered messages arrived: svea's before go2's last.
        assert service.by_robot.index(("svea", 7)) < service.by_robot.index(("go2", N - 1))
        assert ctx.counters["dropped.superseded.robots.odom"] == N - len(go2)
    finally:
        await stop_service(ctx)
        await pub.close()
