"""Gate 2 refuses frames nobody can read before any model sees them; never an empty scene."""

from __future__ import annotations

import asyncio

import cv2
import numpy as np
import pytest

from contracts import (
    FailureEvent,
    FrameRef,
    LatencyTrace,
    Pose,
    SceneInterpretation,
    SyncedPacket,
    encode_frame,
)
from contracts import topics as T
from services.scene.decide import Refusal, check_frame_header, jpeg_size
from services.scene.service import SceneService
from services.settings import Settings
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SystemClock
from shared.runtime import start_service, stop_service
from tests.fakes.robots import grey_jpeg
from tests.pipeline.harness import lab_settings

W, H = 640, 480


def _jpeg(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def _frame(stamp: float, w: int = W, h: int = H) -> FrameRef:
    return FrameRef(robot_id="go2", camera_id="front", seq=1, stamp=stamp, width=w, height=h,
                    camera_pose=Pose(x=0.0, y=0.0, theta=0.0))


def test_the_size_is_read_from_the_header_without_decoding():
    assert jpeg_size(grey_jpeg(320, 200)) == (320, 200)
    big = _jpeg(np.zeros((16, 16, 3), np.uint8))
    # Patch the SOF0 size to 8000x8000: the header says so, no pixel is decoded to find out.
    i = big.index(b"\xff\xc0")
    patched = big[:i + 5] + (8000).to_bytes(2, "big") + (8000).to_bytes(2, "big") + big[i + 9:]
    assert jpeg_size(patched) == (8000, 8000)
    r = check_frame_header(patched, _frame(1.0), max_width=1920, max_height=1200)
    assert isinstance(r, Refusal) and r.reason == "oversized_frame"
    for junk in (b"", b"\xff\xd8", b"\xff\xd8\xff\xe0\x00\x02", b"\xff\xd8\xff\xda\x00\x02", b"GIF89a"):
        out = jpeg_size(junk)
        assert isinstance(out, Refusal) and out.reason == "undecodable_frame"


class _Recorder:
    """A scene backend that records what it was asked (it must never see a refused frame)."""

    name = "recorder"

    def __init__(self) -> None:
        self.calls = 0

    async def interpret(self, jpeg: bytes, frame: FrameRef):
        self.calls += 1
        return {"objects": [], "floor": [], "hazards": [], "goal": None}


async def _run(frames: list[bytes], settings: Settings | None = None, *, stamp_ahead: float = 0.0,
               backend: _Recorder | None = None, same_seq: bool = False):
    broker = MemoryBroker()
    monitor = broker.client("monitor")
    await monitor.start()
    events: list[FailureEvent] = []
    scenes: list[SceneInterpretation] = []

    async def on_event(m: Message) -> None:
        events.append(FailureEvent.from_bytes(m.payload))

    async def on_scene(m: Message) -> None:
        scenes.append(SceneInterpretation.from_bytes(m.payload))

    await monitor.subscribe(T.ALL_EVENTS, on_event)
    await monitor.subscribe(T.SCENE, on_scene)
    backend = backend or _Recorder()
    clock = SystemClock()
    ctx = await start_service(SceneService(settings or lab_settings(), backend=backend), bus=broker.client("scene"),
                              clock=clock, heartbeat=False)
    stamp0 = clock.now()
    try:
        for k, jpeg in enumerate(frames):
            f = _frame(stamp0 if same_seq else clock.now() + stamp_ahead).model_copy(update={"seq": 0 if same_seq else k})
            packet = SyncedPacket(cycle_id=k, stamp=clock.now(), robots={}, frame=f, skew=0.0, trace=LatencyTrace())
            await monitor.publish(T.SYNCED_FRAME, encode_frame(packet, jpeg))
            for _ in range(50 if same_seq else 200):
                if len(events) + len(scenes) > k:
                    break
                await asyncio.sleep(0.01)
    finally:
        await stop_service(ctx)
        await monitor.close()
    return events, scenes, backend


@pytest.mark.parametrize("name,make,reason", [
    ("black", lambda: _jpeg(np.zeros((H, W, 3), np.uint8)), "black_frame"),
    ("corrupt", lambda: grey_jpeg(variant=1)[:300] + b"\x00" * 500, "undecodable_frame"),
    ("truncated", lambda: grey_jpeg(variant=1)[:-2000], "undecodable_frame"),
    ("oversized", lambda: _jpeg(np.full((1300, 2000, 3), 90, np.uint8)), "oversized_frame"),
    ("wrong size", lambda: grey_jpeg(320, 240, variant=1), "inconsistent_frame"),
])
async def test_unreadable_frames_are_refused_scenes_and_never_reach_the_model(name, make, reason):
    events, scenes, backend = await _run([make()])
    assert scenes == [] and backend.calls == 0, name
    assert [e.reason for e in events] == [reason]
    assert events[0].frame_stamp is not None  # invalidates older scenes at the reach gate


async def test_the_same_frame_delivered_twice_is_not_a_frozen_camera():
    broker_frames = [grey_jpeg(variant=1)]
    events, scenes, backend = await _run(broker_frames + broker_frames, same_seq=True)
    assert events == [] and len(scenes) == 1 and backend.calls == 1


async def test_a_frozen_camera_is_refused_after_its_first_frame():
    live = grey_jpeg(variant=1)
    events, scenes, backend = await _run([live, live, grey_jpeg(variant=2)])
    assert len(scenes) == 2 and backend.calls == 2
    assert [e.reason for e in events] == ["frozen_frame"]


async def test_a_frame_from_the_future_is_refused():
    events, scenes, backend = await _run([grey_jpeg(variant=1)], stamp_ahead=1e6)
    assert scenes == [] and backend.calls == 0
    assert [e.reason for e in events] == ["future_stamp"]


class _Buggy(_Recorder):
    async def interpret(self, jpeg: bytes, frame: FrameRef):
        if self.calls == 0:
            self.calls += 1
            raise KeyError("a bug in the backend")
        return await super().interpret(jpeg, frame)


async def test_a_backend_bug_is_a_published_hold_and_the_next_frame_is_interpreted():
    events, scenes, backend = await _run([grey_jpeg(variant=1), grey_jpeg(variant=2)], backend=_Buggy())
    assert [e.reason for e in events] == ["backend_failure"]
    assert len(scenes) == 1 and backend.calls == 2
