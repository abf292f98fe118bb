"""Scene workers on the in-memory bus: shared subscriptions, per-instance health, pipelined
calls spaced over the model period, deadlines from the scene expiry, warm-up, and the
model's own durations in the trace. Geometry keeps the newest scene."""

from __future__ import annotations

import asyncio
import time
from typing import Any

import cv2
import numpy as np

from contracts import (
    FailureEvent,
    FrameRef,
    Health,
    Pose,
    SceneInterpretation,
    SyncedPacket,
    VlmScene,
    encode_frame,
)
from contracts import topics as T
from services.geometry.service import GeometryService
from services.scene.backends.scripted import ScriptedSceneBackend
from services.scene.service import SceneService
from services.settings import Settings
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock, SystemClock
from shared.runtime import ServiceContext, offline_will, start_service, stop_service
from tests.fakes.ollama_server import FakeOllama, delay, reply

SCENE = {"objects": [{"label": "box", "box": [300, 200, 340, 300], "confidence": 0.9}], "floor": [], "hazards": [],
         "summary": "a box"}


def _jpeg(seq: int = 0) -> bytes:
    # Each frame's pixels differ (the scene gate refuses a frozen camera).
    img = np.full((480, 640, 3), 90, np.uint8)
    img[:40, :40] = 40 + (seq * 37) % 180
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def _frame(seq: int, stamp: float) -> bytes:
    frame = FrameRef(robot_id="go2", camera_id="front", seq=seq, stamp=stamp, width=640, height=480,
                     camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
    return encode_frame(SyncedPacket(cycle_id=seq, stamp=stamp, robots={}, frame=frame, skew=0.0), _jpeg(seq))


async def _advance(clock: SimClock, broker: MemoryBroker, t_end: float) -> None:
    while True:
        await broker.settle()
        d = clock.next_deadline()
        if d is None or d > t_end:
            break
        clock.advance_to(d)
    clock.advance_to(t_end)
    await broker.settle()


class Recorder:
    def __init__(self) -> None:
        self.scenes: list[tuple[float, SceneInterpretation]] = []
        self.events: list[FailureEvent] = []
        self.health: dict[str, Health] = {}

    async def attach(self, broker: MemoryBroker, clock: Any) -> None:
        bus = broker.client("recorder")
        await bus.start()

        async def on_scene(msg: Message) -> None:
            self.scenes.append((clock.now(), SceneInterpretation.from_bytes(msg.payload)))

        async def on_event(msg: Message) -> None:
            self.events.append(FailureEvent.from_bytes(msg.payload))

        async def on_health(msg: Message) -> None:
            h = Health.from_bytes(msg.payload)
            self.health[h.instance] = h

        await bus.subscribe(T.SCENE, on_scene)
        await bus.subscribe(T.ALL_EVENTS, on_event)
        await bus.subscribe("reachgate/health/scene/+", on_health)


# --- the in-memory broker has MQTT v5 shared-subscription semantics -----------------------


async def test_memory_bus_hands_each_shared_message_to_one_member_in_turn() -> None:
    broker = MemoryBroker()
    got: dict[str, list[str]] = {"a": [], "b": [], "plain": []}
    buses = {}
    for name in got:
        bus = broker.client(name)
        await bus.start()
        buses[name] = bus

        async def handler(msg: Message, name: str = name) -> None:
            got[name].append(msg.payload.decode())

        await bus.subscribe("t/#" if name == "plain" else T.shared("g", "t/#"), handler)
    for i in range(6):
        await buses["plain"].publish("t/x", str(i).encode())
    await broker.settle()
    assert got["plain"] == [str(i) for i in range(6)]  # an ordinary subscriber sees all
    assert got["a"] + got["b"] and sorted(got["a"] + got["b"]) == [str(i) for i in range(6)]  # once each
    assert len(got["a"]) == len(got["b"]) == 3  # in turn

    # Retained messages are never sent on a shared subscription (MQTT v5 §4.8.2).
    await buses["plain"].publish("t/retained", b"r", retain=True)
    await broker.settle()
    late = broker.client("late")
    await late.start()
    seen: list[bytes] = []

    async def on_late(msg: Message) -> None:
        seen.append(msg.payload)

    await late.subscribe(T.shared("g", "t/#"), on_late)
    await broker.settle()
    assert seen == []

    # A member that is gone gets nothing; the others take its turns.
    await buses["a"].kill()
    got["b"].clear()
    seen.clear()
    for i in range(4):
        await buses["plain"].publish("t/y", str(i).encode())
    await broker.settle()
    assert len(got["b"]) + len(seen) == 4 and len(got["b"]) == len(seen) == 2


# --- two scene workers, one killed ------------------------------------------------------


async def test_two_scene_workers_share_frames_and_a_dead_one_marks_only_itself_offline() -> None:
    settings = Settings(scene={"backend": "scripted", "extra_latency_s": 0.3})
    clock = SimClock(0.0)
    broker = MemoryBroker()
    rec = Recorder()
    await rec.attach(broker, clock)
    ctxs: list[ServiceContext] = []
    for inst in ("w0", "w1"):
        svc = SceneService(settings, backend=ScriptedSceneBackend([SCENE]))
        ctxs.append(await start_service(svc, bus=broker.client(f"scene-{inst}", will=offline_will("scene", inst)),
                                        clock=clock, instance=inst))
    pub = broker.client("sync")
    await pub.start()
    t = 0.0
    for seq in range(1, 21):
        await pub.publish(T.SYNCED_FRAME, _frame(seq, t))
        t += 0.2
        await _advance(clock, broker, t)
    t += 1.0
    await _advance(clock, broker, t)
    seqs = [s.frame.seq for _, s in rec.scenes]
    assert sorted(seqs) == list(range(1, 21))  # each frame once, none lost (0.3 s model, 0.2 s frames, 2 workers)
    assert all(c.counters["published.pipeline.scene"] == 10 for c in ctxs)

    await ctxs[0].bus.kill()  # type: ignore[attr-defined]
    await broker.settle()
    assert rec.health["w0"].status == "offline"
    assert rec.health["w1"].status == "ok"
    rec.scenes.clear()
    for seq in range(21, 31):
        await pub.publish(T.SYNCED_FRAME, _frame(seq, t))
        t += 0.4
        await _advance(clock, broker, t)
    assert [s.frame.seq for _, s in rec.scenes] == list(range(21, 31))  # the survivor takes them all
    assert rec.health["w1"].status == "ok"
    await stop_service(ctxs[1])


# --- pipelining: scenes arrive evenly, and fresh enough ---------------------------------


async def _scene_gaps(max_in_flight: int, latency: float, duration: float = 8.0) -> tuple[float, float]:
    """(largest gap between scenes, largest age a scene reaches before the next arrives)."""
    settings = Settings(scene={"backend": "scripted", "extra_latency_s": latency, "max_in_flight": max_in_flight},
                        geometry={"conversion": {"scene_expiry_s": 3.0}})  # room for the 1-in-flight baseline
    clock = SimClock(0.0)
    broker = MemoryBroker()
    rec = Recorder()
    await rec.attach(broker, clock)
    ctx = await start_service(SceneService(settings, backend=ScriptedSceneBackend([SCENE])),
                              bus=broker.client("scene"), clock=clock, instance="w0")
    pub = broker.client("sync")
    await pub.start()
    t, seq = 0.0, 0
    while t < duration:
        seq += 1
        await pub.publish(T.SYNCED_FRAME, _frame(seq, t))
        t += 0.1
        await _advance(clock, broker, t)
    await stop_service(ctx)
    arrivals = [(at, s.frame.stamp) for at, s in rec.scenes if at > 2.0]  # steady state
    gaps = [b[0] - a[0] for a, b in zip(arrivals, arrivals[1:], strict=False)]
    ages = [b[0] - a[1] for a, b in zip(arrivals, arrivals[1:], strict=False)]
    return max(gaps), max(ages)


async def test_two_calls_in_flight_halve_the_gap_and_keep_scenes_inside_the_expiry() -> None:
    gap1, age1 = await _scene_gaps(1, 0.75)
    gap2, age2 = await _scene_gaps(2, 0.75)
    assert gap1 >= 0.74 and age1 > 1.5  # one call at a time: a 1.5 s expiry is crossed every period
    assert gap2 <= 0.75 / 2 + 0.1 + 1e-6  # starts spaced by latency / 2 (plus one frame period)
    assert age2 <= 1.5 - 0.2  # comfortably inside the default expiry


# --- deadlines: never wait past the scene's expiry --------------------------------------


async def _one_frame_against_fake(server: FakeOllama, frame_age: float, **scene: Any) -> tuple[Recorder, float]:
    settings = Settings(scene={"backend": "ollama", "ollama_host": server.url, "warm_up": False, **scene})
    clock = SystemClock()
    broker = MemoryBroker()
    rec = Recorder()
    await rec.attach(broker, clock)
    svc = SceneService(settings)
    ctx = await start_service(svc, bus=broker.client("scene"), clock=clock, instance="w0", heartbeat=False)
    pub = broker.client("sync")
    await pub.start()
    t0 = time.monotonic()
    await pub.publish(T.SYNCED_FRAME, _frame(1, time.time() - frame_age))
    for _ in range(300):
        await asyncio.sleep(0.01)
        if rec.events or rec.scenes:
            break
    elapsed = time.monotonic() - t0
    await stop_service(ctx)
    await svc.backend.aclose()  # type: ignore[attr-defined]
    return rec, elapsed


async def test_a_model_call_is_not_waited_for_past_the_scene_expiry() -> None:
    with FakeOllama() as server:
        server.script(delay(3.0, "{}"))
        # Frame 1.0 s old; its scene carries tubes (1.3 s long) until 3.0 s: 0.7 s left (timeout 1.2 s).
        rec, elapsed = await _one_frame_against_fake(server, 1.0)
    (event,) = rec.events
    assert event.reason == "timeout" and event.directive == "HOLD" and event.frame_stamp is not None
    assert 0.4 <= elapsed < 0.9, elapsed
    assert not rec.scenes


async def test_a_frame_past_its_expiry_is_refused_without_asking_the_model() -> None:
    with FakeOllama() as server:
        rec, _ = await _one_frame_against_fake(server, 1.8)
        assert server.chats == []
    (event,) = rec.events
    assert event.reason == "frame_expired"


async def test_warm_up_first_then_scenes_carry_the_models_own_durations() -> None:
    with FakeOllama() as server:
        server.script(reply("{}"), reply('{"objects": [], "floor": [], "hazards": [], "summary": "empty room"}'))
        settings = Settings(scene={"backend": "ollama", "ollama_host": server.url})
        clock = SystemClock()
        broker = MemoryBroker()
        rec = Recorder()
        await rec.attach(broker, clock)
        svc = SceneService(settings)
        ctx = await start_service(svc, bus=broker.client("scene"), clock=clock, instance="w0", heartbeat=False)
        for _ in range(200):
            await asyncio.sleep(0.01)
            if server.chats:
                break
        pub = broker.client("sync")
        await pub.start()
        await pub.publish(T.SYNCED_FRAME, _frame(1, time.time()))
        for _ in range(300):
            await asyncio.sleep(0.01)
            if rec.scenes or rec.events:
                break
        await stop_service(ctx)
        await svc.backend.aclose()  # type: ignore[attr-defined]
        warm, call = server.chats
    assert warm.body is not None and warm.body["options"]["num_predict"] == 1 and not warm.images
    assert call.body is not None and call.images
    assert not rec.events
    ((_, interp),) = rec.scenes
    assert interp.trace.model == {"vlm.total": 0.001, "vlm.load": 0.0001, "vlm.prompt_eval": 0.0002,
                                  "vlm.eval": 0.0007}
    assert interp.trace.marks["vlm_out"] >= interp.trace.marks["vlm_in"]


async def test_a_missing_model_at_warm_up_is_reported_and_not_fatal() -> None:
    with FakeOllama(models=["qwen3:8b"]) as server:
        settings = Settings(scene={"backend": "ollama", "ollama_host": server.url})
        clock = SystemClock()
        broker = MemoryBroker()
        rec = Recorder()
        await rec.attach(broker, clock)
        svc = SceneService(settings)
        ctx = await start_service(svc, bus=broker.client("scene"), clock=clock, instance="w0", heartbeat=False)
        for _ in range(200):
            await asyncio.sleep(0.01)
            if rec.events:
                break
        pub = broker.client("sync")
        await pub.start()
        await pub.publish(T.SYNCED_FRAME, _frame(1, time.time()))
        for _ in range(200):
            await asyncio.sleep(0.01)
            if len(rec.events) >= 2:
                break
        await stop_service(ctx)
        await svc.backend.aclose()  # type: ignore[attr-defined]
    assert [e.reason for e in rec.events] == ["model_not_found", "model_not_found"]
    assert "warm-up" in rec.events[0].detail and "ollama pull qwen2.5vl:7b" in rec.events[0].detail


# --- geometry keeps the newest scene ---------------------------------------------------


async def test_geometry_drops_an_older_scene_that_arrives_late() -> None:
    settings = Settings()
    clock = SimClock(10.0)
    broker = MemoryBroker()
    ctx = await start_service(GeometryService(settings), bus=broker.client("geometry"), clock=clock,
                              instance="g0", heartbeat=False)
    pub = broker.client("scene")
    await pub.start()

    def interp(seq: int, stamp: float) -> bytes:
        frame = FrameRef(robot_id="go2", camera_id="front", seq=seq, stamp=stamp, width=640, height=480,
                         camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
        return SceneInterpretation(cycle_id=seq, frame=frame, scene=VlmScene.model_validate(SCENE),
                                   backend="scripted").to_bytes()

    await pub.publish(T.SCENE, interp(2, 9.8))
    await pub.publish(T.SCENE, interp(1, 9.6))  # an older frame's scene, finished later
    await broker.settle()
    assert ctx.counters["dropped.scene_out_of_order"] == 1
    await pub.publish(T.SCENE, interp(3, 9.9))
    await broker.settle()
    assert ctx.counters["dropped.scene_out_of_order"] == 1
    await stop_service(ctx)


async def test_geometry_refuses_a_scene_from_the_future_and_keeps_taking_real_scenes() -> None:
    """Red-team F2: one frame stamped 10^6 s ahead pinned the newest-frame mark, and every
    later real scene was dropped as out of order, with no event and no geometric scene."""
    from contracts import StreamStamp, SyncedRobotState
    from tests.geometry._scenes import floor_image_polygon

    settings = Settings()
    clock = SimClock(100.0)
    broker = MemoryBroker()
    ctx = await start_service(GeometryService(settings), bus=broker.client("geometry"), clock=clock,
                              instance="g0", heartbeat=False)
    pub = broker.client("scene")
    mon = broker.client("monitor")
    await pub.start()
    await mon.start()
    scenes: list[Message] = []
    events: list[FailureEvent] = []

    async def on_geometry(msg: Message) -> None:
        scenes.append(msg)

    async def on_event(msg: Message) -> None:
        events.append(FailureEvent.model_validate_json(msg.payload))

    await mon.subscribe(T.GEOMETRY, on_geometry)
    await mon.subscribe(T.events("geometry"), on_event)
    floor = {"objects": [], "floor": [{"label": "floor", "polygon": floor_image_polygon()}], "hazards": []}
    at = {rid: (0.0, 0.0) if rid == settings.camera_robot else (0.0, -2.0) for rid in settings.robots}

    def states(now: float) -> bytes:
        robots = {rid: SyncedRobotState(robot_id=rid, pose=Pose(x=x, y=y, theta=0.0, sigma_xy=0.02, sigma_theta=0.01),
                                        v=0.0, omega=0.0, yaw_rate=0.0, mode="active",
                                        streams=[StreamStamp(stream="odom", seq=1, stamp=now)])
                  for rid, (x, y) in at.items()}
        return SyncedPacket(cycle_id=1, stamp=now, robots=robots, skew=0.0).to_bytes()

    def interp(seq: int, stamp: float) -> bytes:
        frame = FrameRef(robot_id="go2", camera_id="front", seq=seq, stamp=stamp, width=640, height=480,
                         camera_pose=Pose(x=0.0, y=0.0, theta=0.0, sigma_xy=0.02, sigma_theta=0.01))
        return SceneInterpretation(cycle_id=seq, frame=frame, scene=VlmScene.model_validate(floor),
                                   backend="scripted").to_bytes()

    async def settle() -> None:
        for _ in range(20):
            await broker.settle()
            await asyncio.sleep(0)

    await pub.publish(T.SYNCED, states(clock.now()))
    await pub.publish(T.SCENE, interp(1, clock.now() + 1e6))
    await settle()
    assert [e.reason for e in events] == ["scene_from_future"]
    for k in range(3):
        clock.advance_to(clock.now() + 0.5)
        await pub.publish(T.SYNCED, states(clock.now()))
        await pub.publish(T.SCENE, interp(2 + k, clock.now() - 0.2))
        await settle()
    assert len(scenes) == 3  # every real scene after it is converted and published
    assert [e.reason for e in events] == ["scene_from_future"]
    assert "dropped.scene_out_of_order" not in ctx.counters
    await stop_service(ctx)


def test_serve_refuses_an_instance_name_that_is_not_a_topic_level(capsys) -> None:  # type: ignore[no-untyped-def]
    import pytest

    from shared.cli import main

    with pytest.raises(SystemExit) as err:
        main(["serve", "scene", "--instance", "a/b"])
    assert err.value.code == 2
    assert "--instance: expected 1-64 characters without '/', '+' or '#'" in capsys.readouterr().err
