"""Gate 2 wiring: the latest synced frame → backend → validated SceneInterpretation.

Never forwards an output that failed validation: a refusal becomes a HOLD FailureEvent
carrying the frame stamp, which also invalidates older scenes at the reach gate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from contracts import SceneInterpretation, SyncedPacket, decode_frame
from contracts import topics as T
from services.scene.backends.base import BackendError, SceneBackend
from services.scene.decide import Refusal, validate_scene
from shared.bus import Message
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

    async def setup(self, ctx: ServiceContext) -> None:
        self.inbox: LatestOnly[tuple[SyncedPacket, bytes]] = LatestOnly(ctx, "frame")

        async def on_frame(decoded: tuple[SyncedPacket, bytes], raw: Message) -> None:
            self.inbox.offer(decoded)

        await ctx.subscribe(T.SYNCED_FRAME, on_frame, decode=lambda b: decode_frame(b, SyncedPacket))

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
        try:
            raw = await self.backend.interpret(jpeg, frame)
        except BackendError as exc:
            await ctx.fail(exc.reason, detail=exc.detail, cycle_id=packet.cycle_id, frame_stamp=frame.stamp)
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
