"""Fuzz a running stack: hostile messages on every topic each gate subscribes to.

`fuzz_stack` starts the six services (no robots: every SAFE command would have to come
from the fuzz), publishes `n` hostile messages (see `hostile.py`) plus every
`refused_valid` case, then checks what a user would notice:
- no service died (every task alive, heartbeats still published);
- every invalid message was counted as `rejected.invalid_payload` by every service that
  subscribes to its topic, and every refused valid message under its reason;
- no SAFE decision and no SAFE command;
- bounded memory (peak RSS growth);
- afterwards a real robot stream is admitted again and a real scene replaces any pinned
  one (nothing the fuzz sent locks a gate).
Used by `tests/fuzz/test_fuzz.py` (short) and `scripts/fuzz.py` (long).
"""

from __future__ import annotations

import asyncio
import random
import resource
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from contracts import CommandPacket, Decision, Imu, Odometry, RobotState, Sigma, SyncedPacket
from contracts import topics as T
from services.scene.backends.scripted import ScriptedSceneBackend
from shared.bus import Bus, Message, PayloadTooLarge
from shared.bus.memory import MemoryBroker
from shared.bus.mqtt import MqttBus
from shared.clock import SystemClock
from shared.runtime import ServiceContext, offline_will, start_service, stop_service
from shared.stack import SERVICES, build_service
from tests.fuzz.hostile import (
    Hostile,
    garbage,
    hostile_message,
    refused_valid_messages,
    seeds,
    topics,
)
from tests.pipeline.harness import CLEAR_SCENE, lab_settings

#: Topic kinds each service subscribes to (as wired in services/*/service.py).
SUBSCRIBED: dict[str, tuple[str, ...]] = {
    "sync": ("odom", "imu", "state", "camera"),
    "scene": ("frame",),
    "geometry": ("scene", "synced"),
    "reasoner": ("geometry", "synced"),
    "reach": ("geometry", "proposal", "events", "state", "synced"),
    "command": ("decision", "events"),
}


@dataclass
class FuzzReport:
    sent: Counter[str] = field(default_factory=Counter)  # topic kind → invalid messages sent
    refused_valid: list[str] = field(default_factory=list)
    safe_decisions: int = 0
    safe_commands: int = 0
    counters: dict[str, dict[str, int]] = field(default_factory=dict)
    missing_counts: dict[str, tuple[int, int]] = field(default_factory=dict)  # service → (counted, expected)
    missing_reasons: list[str] = field(default_factory=list)
    dead: list[str] = field(default_factory=list)
    rss_growth_mb: float = 0.0
    stream_admitted_after: bool = False
    scene_replaced_after: bool = False
    too_large_refused: int = 0

    def problems(self, *, delivery: float = 1.0) -> list[str]:
        out = []
        if self.dead:
            out.append(f"services died: {self.dead}")
        for name, (got, want) in self.missing_counts.items():
            if got < delivery * want:
                out.append(f"{name}: counted {got} invalid payloads of {want} sent to it")
        if self.missing_reasons:
            out.append(f"refused valid messages not counted: {self.missing_reasons}")
        if self.safe_decisions or self.safe_commands:
            out.append(f"SAFE from invalid input: {self.safe_decisions} decisions, {self.safe_commands} commands")
        if not self.stream_admitted_after:
            out.append("a real robot stream was not admitted after the fuzz (locked out)")
        if not self.scene_replaced_after:
            out.append("a real scene did not replace the fuzzed one at the reach gate (pinned)")
        return out


def _kind_of(topic: str) -> str:
    return next(k for k, (t, _, _) in topics().items() if t == topic or (k == "imu" and topic == T.imu("svea"))
                or (k == "camera" and topic == T.camera("svea")) or (k == "odom" and topic == T.odom("ghost"))
                or (k == "events" and topic.startswith(T.events(""))))


async def _wait(pred: Any, timeout: float) -> bool:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not pred():
        if loop.time() > end:
            return False
        await asyncio.sleep(0.01)
    return True


async def fuzz_stack(*, n: int = 400, seed: int = 0, bus_kind: str = "memory", broker_url: str | None = None,
                     pace_s: float = 0.0, max_garbage: int = 4096, settings: Any = None) -> FuzzReport:
    settings = settings if settings is not None else lab_settings()
    clock = SystemClock()
    memory = MemoryBroker(max_payload=settings.max_payload) if bus_kind == "memory" else None

    def bus(name: str, will: Any = None) -> Bus:
        if memory is not None:
            return memory.client(name, will=will)
        assert broker_url is not None
        return MqttBus(url=broker_url, client_id=f"fuzz{seed}-{name}", will=will, max_payload=settings.max_payload,
                       backoff_max=0.5)

    report = FuzzReport()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    monitor = bus("monitor")
    synced_after: list[SyncedPacket] = []
    admitted_from = [float("inf")]

    async def on_decision(m: Message) -> None:
        try:
            d = Decision.from_bytes(m.payload)
        except ValueError:
            return  # the fuzzer's own invalid decisions
        report.safe_decisions += d.sigma is Sigma.SAFE

    async def on_command(m: Message) -> None:
        try:
            c = CommandPacket.from_bytes(m.payload)
        except ValueError:
            return
        report.safe_commands += c.sigma is Sigma.SAFE

    async def on_synced(m: Message) -> None:
        try:
            p = SyncedPacket.from_bytes(m.payload)
        except ValueError:
            return
        if p.stamp >= admitted_from[0]:
            synced_after.append(p)

    await monitor.start()
    await monitor.subscribe(T.ALL_DECISIONS, on_decision)
    await monitor.subscribe(T.ALL_COMMANDS, on_command)
    await monitor.subscribe(T.SYNCED, on_synced)
    ctxs: dict[str, ServiceContext] = {}
    services: dict[str, Any] = {}
    for name in SERVICES:
        kw = {"backend": ScriptedSceneBackend([CLEAR_SCENE])} if name == "scene" else {}
        services[name] = build_service(name, settings, **kw)
        ctxs[name] = await start_service(services[name], bus=bus(name, offline_will(name, "0")), clock=clock)
    try:
        if memory is None:
            ok = await _wait(lambda: monitor.connected and all(c.bus.connected for c in ctxs.values()), 10.0)
            assert ok, "fuzz stack did not connect"
            await asyncio.sleep(0.3)  # subscriptions in place
        health0 = {k: c.counters.get(f"published.health.{k}", 0) for k, c in ctxs.items()}
        r = random.Random(seed)
        kinds = list(topics())
        all_topics = [t for t, _, _ in topics().values()]
        for i in range(n):
            if r.random() < 0.15:
                msg = garbage(r, all_topics, max_len=max_garbage)
            else:
                msg = hostile_message(r.choice(kinds), clock.now(), r)
            try:
                await monitor.publish(msg.topic, msg.payload)
            except PayloadTooLarge:
                report.too_large_refused += 1
                continue
            report.sent[_kind_of(msg.topic)] += 1
            if pace_s:
                await asyncio.sleep(pace_s)
            elif i % 8 == 0:
                await asyncio.sleep(0)
        # Oversized: just under the broker's packet limit, and over it (refused by the client).
        for topic in (T.camera("go2"), T.SYNCED_FRAME):
            for size in (settings.max_payload - 4096, settings.max_payload + 1):
                try:
                    await monitor.publish(topic, b"RGF1" + r.randbytes(size - 4))
                except PayloadTooLarge:
                    report.too_large_refused += 1
                    continue
                report.sent[_kind_of(topic)] += 1
        for msg in refused_valid_messages(clock.now()):
            await _publish_and_count(monitor, msg, ctxs, report)
        expected = {name: sum(report.sent[k] for k in kinds_) for name, kinds_ in SUBSCRIBED.items()}
        await _wait(lambda: all(ctxs[s].counters.get("rejected.invalid_payload", 0) >= e for s, e in expected.items()),
                    10.0)
        report.missing_counts = {s: (ctxs[s].counters.get("rejected.invalid_payload", 0), e) for s, e in expected.items()}
        await _wait(lambda: all(ctxs[k].counters.get(f"published.health.{k}", 0) > health0[k] for k in ctxs), 3.0)
        report.dead = [k for k, c in ctxs.items() if any(t.done() for t in c._tasks)
                       or c.counters.get(f"published.health.{k}", 0) <= health0[k]]
        await _after_the_fuzz(monitor, clock, services, report, synced_after, admitted_from)
    finally:
        report.counters = {k: dict(c.counters) for k, c in ctxs.items()}
        for c in ctxs.values():
            await stop_service(c)
        await monitor.close()
    report.rss_growth_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024.0
    return report


async def _publish_and_count(monitor: Bus, msg: Hostile, ctxs: dict[str, ServiceContext], report: FuzzReport) -> None:
    def total() -> int:
        return sum(c.counters.get(f"rejected.{msg.reason}", 0) for c in ctxs.values())

    before = total()
    await monitor.publish(msg.topic, msg.payload)
    report.refused_valid.append(msg.what)
    # One at a time: the scene gate keeps only the latest frame (a drop is not a refusal).
    if not await _wait(lambda: total() > before, 5.0):
        report.missing_reasons.append(f"{msg.what} → {msg.reason}")


async def _after_the_fuzz(monitor: Bus, clock: SystemClock, services: dict[str, Any], report: FuzzReport,
                          synced_after: list[SyncedPacket], admitted_from: list[float]) -> None:
    """Real streams and a real scene must get through again."""
    admitted_from[0] = clock.now()
    for k in range(15):
        now = clock.now()
        for rid, y in (("go2", 1.0), ("svea", -1.2)):
            await monitor.publish(T.odom(rid), Odometry(robot_id=rid, seq=1000 + k, stamp=now, x=0.0, y=y, theta=0.0,
                                                        v=0.0, omega=0.0).to_bytes())
            await monitor.publish(T.imu(rid), Imu(robot_id=rid, seq=1000 + k, stamp=now, yaw_rate=0.0).to_bytes())
            await monitor.publish(T.state(rid), RobotState(robot_id=rid, seq=1000 + k, stamp=now).to_bytes())
        await asyncio.sleep(0.02)
    report.stream_admitted_after = await _wait(lambda: bool(synced_after), 2.0)
    real = seeds(clock.now())["geometry"].model_copy(update={"cycle_id": 424242})
    await monitor.publish(T.GEOMETRY, real.to_bytes())
    reach = services["reach"]
    report.scene_replaced_after = await _wait(lambda: reach.gate.scene is not None and reach.gate.scene.cycle_id == 424242, 3.0)
