"""Gate 2 wiring: the latest synced frame → backend → validated SceneInterpretation.

Never forwards an output that failed validation: a refusal becomes a HOLD FailureEvent
carrying the frame stamp, which also invalidates older scenes at the reach gate. The
frame is checked before any model sees it (size from the JPEG header, then decoded off
the event loop: undecodable, black or frozen frames are refused); a frame that cannot be
read is a refused scene, never an empty one.

Scale-out: workers subscribe through the MQTT v5 shared subscription
`$share/<scene.share_group>/reachgate/pipeline/frame`, so the broker hands each frame to
one worker; each worker keeps only the newest frame it was handed (a latest-only
`Mailbox`, DESIGN rule 2).
Within one worker, `scene.max_in_flight` calls may run at once, their starts spaced by
the measured latency / max_in_flight, so scenes arrive evenly. A call is never waited
for past the moment its frame's scene could no longer carry a tube (its expiry,
geometry.conversion.scene_expiry_s, less the longest tube: the latency budget, services.settings).
Results carry their frame (stamp, seq): geometry keeps the newest and drops one that
arrives late.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from contracts import FrameRef, SceneInterpretation, SyncedPacket, decode_frame
from contracts import topics as T
from services.scene.backends.base import BackendError, ModelReply, SceneBackend
from services.scene.decide import Refusal, check_frame_header, check_frame_pixels, validate_scene
from services.settings import Settings, longest_tube_s
from shared.backend import warm_up
from shared.clock import SystemClock, within
from shared.limits import at_most
from shared.runtime import Mailbox, Service, ServiceContext

#: Weight of the newest measurement in the latency estimate that spaces call starts.
LATENCY_SMOOTHING = 0.3


def make_backend(settings: Settings) -> SceneBackend:
    cfg = settings.scene
    if cfg.backend == "pixels":
        # lazy-import: only the configured backend is loaded
        from services.scene.backends.pixels import PixelSceneInterpreter

        return PixelSceneInterpreter()
    if cfg.backend == "ollama":
        # lazy-import: only the configured backend is loaded
        from services.scene.backends.ollama import OllamaSceneBackend

        bounds = cfg.image_bounds()
        return OllamaSceneBackend(host=cfg.ollama_host, model=cfg.ollama_model, timeout_s=cfg.timeout_s,
                                  options=cfg.ollama_options(), image_factor=bounds["factor"],
                                  image_min_pixels=bounds["min_pixels"], image_max_pixels=bounds["max_pixels"])
    # lazy-import: only the configured backend is loaded
    from services.scene.backends.scripted import ScriptedSceneBackend

    if cfg.script is None:
        raise ValueError("scene.script: the scripted backend needs a script file")
    return ScriptedSceneBackend.from_file(cfg.script)


class SceneService(Service):
    name = "scene"

    def __init__(self, settings: Settings, backend: SceneBackend | None = None) -> None:
        self.settings = settings
        self.cfg = settings.scene
        # A scene is usable while a tube started now still ends before its expiry.
        self.expiry_s = settings.geometry.conversion.scene_expiry_s - longest_tube_s(settings)
        self.backend = backend if backend is not None else make_backend(settings)
        #: Expected seconds per call: the configured latency until calls are measured.
        self.latency_s = self.cfg.model_latency_s
        self._calls: set[asyncio.Task[None]] = set()
        #: Pixel digest of the last decoded frame per camera (frozen-frame check).
        self._last_digest: dict[tuple[str, str], bytes] = {}
        #: (seq, stamp) of the last frame per camera: a repeat delivery is not a frozen camera.
        self._last_frame: dict[tuple[str, str], tuple[int, float]] = {}

    async def setup(self, ctx: ServiceContext) -> None:
        # Latest-only delivery (DESIGN rule 2): the run loop takes the newest frame when a
        # call slot is free; frames replaced meanwhile are counted
        # (`dropped.superseded.pipeline.frame`).
        self.inbox: Mailbox = await ctx.mailbox(T.shared(self.cfg.share_group, T.SYNCED_FRAME),
                                                decode=lambda b: decode_frame(b, SyncedPacket))

    async def _off_loop(self, ctx: ServiceContext, fn: Callable[[bytes], Any], arg: bytes) -> Any:
        # Decoding blocks for milliseconds: in real time it runs in a worker thread so the
        # loop keeps serving. Under simulated time the loop's stall costs no simulated
        # time, and a thread would let the clock advance mid-decode (not reproducible).
        if isinstance(ctx.clock, SystemClock):
            return await asyncio.to_thread(fn, arg)
        return fn(arg)

    async def run(self, ctx: ServiceContext) -> None:
        await self.warm_up(ctx)
        slots = asyncio.Semaphore(self.cfg.max_in_flight)
        last_start = -math.inf
        try:
            while True:
                await slots.acquire()
                if self.cfg.max_in_flight > 1:
                    # Spread starts over the model period so scenes arrive evenly, not in bursts.
                    wait = last_start + self.latency_s / self.cfg.max_in_flight - ctx.clock.now()
                    if wait > 0:
                        await ctx.clock.sleep(wait)
                (packet, jpeg), _ = await self.inbox.take()
                last_start = ctx.clock.now()
                call = asyncio.ensure_future(self._interpret_and_release(ctx, packet, jpeg, slots))
                call.set_name(f"scene[{ctx.instance}].call")
                self._calls.add(call)
                call.add_done_callback(self._calls.discard)
        finally:
            for call in list(self._calls):
                call.cancel()

    async def warm_up(self, ctx: ServiceContext) -> None:
        await warm_up(ctx, self.backend, enabled=self.cfg.warm_up, timeout_s=self.cfg.warm_up_timeout_s)

    async def _interpret_and_release(self, ctx: ServiceContext, packet: SyncedPacket, jpeg: bytes,
                                     slots: asyncio.Semaphore) -> None:
        try:
            await self.interpret(ctx, packet, jpeg)
        except Exception as exc:  # noqa: BLE001 - a bug must end in a HOLD, never in silence
            await ctx.fail("scene_error", detail=f"{type(exc).__name__}: {exc}", cycle_id=packet.cycle_id,
                           frame_stamp=packet.frame.stamp if packet.frame else None)
        finally:
            slots.release()

    def budget_s(self, frame: FrameRef, now: float) -> float:
        """How long this frame's call may take: the timeout, or less when its scene would
        expire sooner (a later answer could only be refused as expired)."""
        return min(self.cfg.timeout_s, frame.stamp + self.expiry_s - now)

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
        key = (frame.robot_id, frame.camera_id)
        if self._last_frame.get(key) == (frame.seq, frame.stamp):
            # The same frame delivered again (two sync instances, a broker redelivery): not
            # a frozen camera, and nothing new to interpret.
            ctx.count("dropped.duplicate_frame")
            return
        self._last_frame[key] = (frame.seq, frame.stamp)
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
        # What is left of the frame's life after the checks: the model gets no more.
        budget = self.budget_s(frame, ctx.clock.now())
        if not budget > 0:
            await ctx.fail("frame_expired", detail=f"frame is {ctx.clock.now() - frame.stamp:.3f} s old, past the "
                                                   f"{self.expiry_s:.3g} s its scene could carry a tube before the model was asked",
                           cycle_id=packet.cycle_id, frame_stamp=frame.stamp)
            return
        try:
            raw = await self._call(ctx, jpeg, frame, budget)
        except BackendError as exc:
            await ctx.fail(exc.reason, detail=exc.detail, cycle_id=packet.cycle_id, frame_stamp=frame.stamp)
            return
        except Exception as exc:  # a backend bug is a failed interpretation, not a dead gate
            ctx.log.exception("backend_failure", error=str(exc)[:200])
            await ctx.fail("backend_failure", detail=f"{type(exc).__name__}: {str(exc)[:300]}",
                           cycle_id=packet.cycle_id, frame_stamp=frame.stamp, log=False)
            return
        t_out = ctx.clock.now()
        self.latency_s = (1 - LATENCY_SMOOTHING) * self.latency_s + LATENCY_SMOOTHING * (t_out - t_in)
        durations: dict[str, float] = {}
        if isinstance(raw, ModelReply):
            durations = raw.durations
            raw = raw.text
        result = validate_scene(raw, frame, border_px=self.cfg.border_tolerance_px)
        if isinstance(result, Refusal):
            await ctx.fail(result.reason, detail=result.detail, cycle_id=packet.cycle_id,
                           frame_stamp=frame.stamp)
            return
        trace = packet.trace.mark("vlm_in", t_in).mark("vlm_out", t_out).with_model("vlm", durations)
        await ctx.publish(T.SCENE, SceneInterpretation(cycle_id=packet.cycle_id, frame=frame, scene=result,
                                                       backend=self.backend.name, trace=trace))

    async def _call(self, ctx: ServiceContext, jpeg: bytes, frame: FrameRef,
                    budget: float) -> str | dict[str, Any] | ModelReply:
        """The backend's answer (plus the simulated lab's added latency) within `budget`
        seconds on the service clock, or BackendError("timeout")."""

        async def answer() -> str | dict[str, Any] | ModelReply:
            raw = await self.backend.interpret(jpeg, frame)
            if self.cfg.extra_latency_s:
                await ctx.clock.sleep(self.cfg.extra_latency_s)
            return raw

        try:
            return await within(ctx.clock, answer(), budget)
        except TimeoutError:
            raise BackendError("timeout", f"no scene for frame #{frame.seq} within {budget:.3f} s "
                                          f"(scene.timeout_s={self.cfg.timeout_s:g}, or the frame's remaining "
                                          f"life: {self.expiry_s:.3g} s of usable scene age)") from None


def _decode(jpeg: bytes) -> Any:
    return cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
