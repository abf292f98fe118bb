"""Stamps are judged against the receiving gate's clock: a message from the future, or a
burst of them, can neither pin a gate nor lock the real stream out."""

from __future__ import annotations

import asyncio
import math

from contracts import (
    CameraFrameHeader,
    FailureEvent,
    GeometricScene,
    encode_frame,
)
from contracts import topics as T
from services.reach.service import ReachService
from services.sync.decide import StreamBuffers, assemble
from services.sync.service import SyncService
from services.sync.settings import SyncSettings
from shared.bus.memory import MemoryBroker
from shared.clock import SystemClock
from shared.runtime import start_service, stop_service
from tests.fakes.robots import grey_jpeg
from tests.pipeline.harness import lab_settings

ODOM = ("go2", "odom")


def test_telemetry_stamped_ahead_within_the_bound_cannot_lock_the_real_stream_out():
    b = StreamBuffers(SyncSettings(max_future=0.05))
    period, latency = 0.02, 0.012
    now = 100.0
    real_used = []
    for k in range(50):
        t_real = now - latency
        assert b.ingest(ODOM, k, t_real, ("real", k), now=now) is None, k
        # A spoofed (or skewed) publisher keeps sending 49 ms ahead, with a shifted pose.
        b.ingest(ODOM, 10_000 + k, now + 0.049, ("spoof", k), now=now)
        now += period / 2
        sample = b.latest(ODOM, now)
        assert sample is not None and sample.value[0] == "real", (k, sample)
        real_used.append(sample.value[1])
        now += period / 2
    assert real_used == list(range(50))  # every real sample was accepted and used
    assert b.evicted >= 49


def test_beyond_the_bound_is_refused_and_non_finite_stamps_refuse():
    b = StreamBuffers(SyncSettings(max_future=0.05))
    assert b.ingest(ODOM, 1, 1e6, None, now=10.0).reason == "future_stamp"
    assert b.ingest(ODOM, 1, math.nan, None, now=10.0).reason == "invalid_stamp"
    assert b.ingest(ODOM, 1, math.inf, None, now=10.0).reason == "invalid_stamp"
    assert b.latest(ODOM) is None


def test_a_sample_ahead_of_the_clock_waits_for_its_time_before_it_is_used():
    b = StreamBuffers(SyncSettings(max_future=0.05))
    b.ingest(ODOM, 1, 10.03, "ahead", now=10.0)
    assert b.latest(ODOM, 10.0) is None
    assert assemble(b, [ODOM], now=10.0).reason == "missing_stream"
    assert b.latest(ODOM, 10.03).value == "ahead"


def test_a_nan_age_or_skew_refuses():
    b = StreamBuffers(SyncSettings())
    b.ingest(ODOM, 1, 10.0, None, now=10.0)
    assert assemble(b, [ODOM], now=math.nan).reason in {"missing_stream", "stale_input"}


async def _until(pred, timeout=3.0):
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not pred():
        assert loop.time() < end, "timed out"
        await asyncio.sleep(0.01)


async def test_frames_are_accepted_only_from_the_camera_robot():
    broker = MemoryBroker()
    monitor = broker.client("monitor")
    await monitor.start()
    settings = lab_settings()
    service = SyncService(settings)
    ctx = await start_service(service, bus=broker.client("sync"), clock=SystemClock(), heartbeat=False)
    try:
        now = ctx.clock.now()
        jpeg = grey_jpeg(variant=1)
        for rid in ("svea", "go2"):
            header = CameraFrameHeader(robot_id=rid, seq=1, stamp=now, width=640, height=480)
            await monitor.publish(T.camera(rid), encode_frame(header, jpeg))
        await _until(lambda: ctx.counters.get("rejected.not_a_camera_robot", 0) == 1
                     and service.buffers.latest(("go2", "camera")) is not None)
        assert service.buffers.latest(("svea", "camera")) is None
    finally:
        await stop_service(ctx)
        await monitor.close()


def _scene(observed_at: float, cycle_id: int) -> GeometricScene:
    return GeometricScene(cycle_id=cycle_id, observed_at=observed_at, expires_at=observed_at + 1.5, frame=None,
                          obstacles=[], free_space=None, robots={})


async def test_a_scene_or_event_from_the_future_cannot_pin_the_reach_gate():
    broker = MemoryBroker()
    monitor = broker.client("monitor")
    await monitor.start()
    service = ReachService(lab_settings())
    ctx = await start_service(service, bus=broker.client("reach"), clock=SystemClock(), heartbeat=False)
    try:
        now = ctx.clock.now()
        await monitor.publish(T.GEOMETRY, _scene(now + 1e6, 1).to_bytes())
        await monitor.publish(T.events("scene"), FailureEvent(stage="scene", reason="x", stamp=now,
                                                              frame_stamp=now + 1e6).to_bytes())
        await monitor.publish(T.GEOMETRY, _scene(now, 2).to_bytes())
        await _until(lambda: service.gate.scene is not None and service.gate.scene.cycle_id == 2)
        assert service.gate.invalid is None
        assert ctx.counters["rejected.future_scene"] == 1
        assert ctx.counters["rejected.future_event"] == 1
        assert ctx.counters.get("rejected.older_scene", 0) == 0
    finally:
        await stop_service(ctx)
        await monitor.close()
