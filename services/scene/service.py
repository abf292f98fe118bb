"""Gate 2 wiring: the latest synced frame → backend → validated SceneInterpretation.

Never forwards an output that failed validation: a refusal becomes a HOLD FailureEvent
carrying the frame stamp, which also invalidates older scenes at the reach gate. The
frame is checked before any model sees it (size from the JPEG header, then decoded off
the event loop: undecodable, black or frozen frames are refused); a frame that cannot be
read is a refused scene, never an empty one.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from contracts import SceneInterpretation, SyncedPacket, decode_frame
from contracts import topics as T
from services.scene.backends.base import BackendError, SceneBackend
from services.scene.decide import Refusal, check_frame_header, check_frame_pixels, validate_scene
from shared.bus import Message
from shared.clock import SystemClock
from shared.limits import at_most
from shared.runtime import LatestOnly, Service, ServiceContext

if TYPE_CHECKING:
    from shared.settings import Settings


def make_backend(settings: Settings) -> SceneBackend:
    cfg = settings.scene
    if cfg.backend == "pixels":
        from services.scene.backends.pixels import PixelSceneInterpreter

        return PixelSceneInterpreter()
    if cfg.backend == "ollama":
        from services.scene.backends.ollama import OllamaSceneBackend

        return OllamaSceneBackend(host=cfg.ollama_host, model=cfg.ollama_model, timeout_s=cfg.timeout_s)
    from services.scene.backends.scripted import ScriptedSceneBackend

    if cfg.script is None:
        raise ValueError("scene.script: the scripted backend needs a script file")
    return ScriptedSceneBackend.from_file(cfg.script)


class SceneService(Service):
    name = "scene"

    def __init__(self, settings: Settings, backend: SceneBackend | None = None) -> None:
        self.settings = settings
        self.cfg = settings.scene
        self.backend = backend if backend is not None else make_backend(settings)
        #: Pixel digest of the last decoded frame per camera (frozen-frame check).
        self._last_digest: dict[tuple[str, str], bytes] = {}

    async def setup(self, ctx: ServiceContext) -> None:
        self.inbox: LatestOnly[tuple[SyncedPacket, bytes]] = LatestOnly(ctx, "frame")

        async def on_frame(decoded: tuple[SyncedPacket, bytes], raw: Message) -> None:
            self.inbox.offer(decoded)

        await ctx.subscribe(T.SYNCED_FRAME, on_frame, decode=lambda b: decode_frame(b, SyncedPacket))

    async def _off_loop(self, ctx: ServiceContext, fn: Callable[[bytes], Any], arg: bytes) -> Any:
        # Decoding blocks for milliseconds: in real time it runs in a worker thread so the
        # loop keeps serving. Under simulated time the loop's stall costs no simulated
        # time, and a thread would let the clock advance mid-decode (not reproducible).
        if isinstance(ctx.clock, SystemClock):
            return await asyncio.to_thread(fn, arg)
        return fn(arg)

    async def run(self, ctx: ServiceContext) -> None:
        while True:
            packet, jpeg = await self.inbox.take()
            await self.interpret(ctx, packet, jpeg)

    async def interpret(self, ctx: ServiceContext, packet: SyncedPacket, jpeg: bytes) -> None:
        frame = packet.frame
        if frame is None:
            ctx.count("rejected.frame_without_reference")
            ctx.log.warning("frame_without_reference", cycle_id=packet.cycle_id)
            return
        t_in = ctx.clock.now()
        if not at_most(frame.stamp, t_in + self.cfg.max_future_s):
            # A frame from the future would pin every later, real scene as "older".
            await ctx.fail("future_stamp", detail=f"frame stamp {frame.stamp:.3f} is {frame.stamp - t_in:.3f} s ahead",
                           cycle_id=packet.cycle_id)
            return
        refusal = check_frame_header(jpeg, frame, max_width=self.cfg.max_width, max_height=self.cfg.max_height)
        if refusal is None:
            pixels = await self._off_loop(ctx, _decode, jpeg)
            refusal, digest = check_frame_pixels(pixels, self._last_digest.get((frame.robot_id, frame.camera_id)),
                                                 black_level=self.cfg.black_level)
            if digest is not None:
                self._last_digest[(frame.robot_id, frame.camera_id)] = digest
        if refusal is not None:
            # Never an empty scene: a frame nobody can read says nothing is free.
            await ctx.fail(refusal.reason, detail=refusal.detail, cycle_id=packet.cycle_id, frame_stamp=frame.stamp)
            return
        try:
            raw = await self.backend.interpret(jpeg, frame)
        except BackendError as exc:
            await ctx.fail(exc.reason, detail=exc.detail, cycle_id=packet.cycle_id, frame_stamp=frame.stamp)
            return
        except Exception as exc:  # a backend bug is a failed interpretation, not a dead gate
            ctx.log.exception("backend_failure", error=str(exc)[:200])
            await ctx.fail("backend_failure", detail=f"{type(exc).__name__}: {str(exc)[:300]}",
                           cycle_id=packet.cycle_id, frame_stamp=frame.stamp, log=False)
            return
        if self.cfg.extra_latency_s:
            await ctx.clock.sleep(self.cfg.extra_latency_s)
        result = validate_scene(raw, frame, border_px=self.cfg.border_tolerance_px)
        if isinstance(result, Refusal):
            await ctx.fail(result.reason, detail=result.detail, cycle_id=packet.cycle_id,
                           frame_stamp=frame.stamp)
            return
        trace = packet.trace.mark("vlm_in", t_in).mark("vlm_out", ctx.clock.now())
        await ctx.publish(T.SCENE, SceneInterpretation(cycle_id=packet.cycle_id, frame=frame, scene=result,
                                                       backend=self.backend.name, trace=trace))


def _decode(jpeg: bytes) -> Any:
    return cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
