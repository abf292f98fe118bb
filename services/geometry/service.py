"""Gate 3 wiring: the latest validated scene (+ current robot poses) → GeometricScene.

The service owns gate 3's world model (`shared.geometry.world_model`): every accepted
scene of a camera robot is remembered in it, and every scene it publishes is built from
it, so space no camera has observed is never free. Refusals of the conversion (implausible footprints, degenerate polygons, a corridor that
does not contain a robot, an expired scene) become HOLD FailureEvents carrying the frame
stamp; items dropped inside an accepted scene (a box above the horizon, say) are counted
and logged by reason.

Robot poses come from the newest state packet, which holds every configured robot (the
sync gate publishes none while a robot has never been heard from). A robot the sync
gate holds (`held`) is there at its newest, older pose; the scene built with it stays
sound because the reach gate holds that robot and, in every other robot's check, grows
its set from that pose by everything the platform can do over the state's age: the set
contains the robot standing still at the old pose (its input hull contains zero), so
the pose's body disc, which is counted as free space here, and detections associated
with the robot there are covered by the robot's own set whatever it did since.
"""

from __future__ import annotations

import math

from contracts import SceneInterpretation, SyncedPacket
from contracts import topics as T
from services.geometry.decide import (
    GeometryMemory,
    decide_scene,
    model_grid_conversion,
    scene_admission,
)
from services.settings import Settings
from shared.bus import Message
from shared.geometry.convert import GeometryRejection, new_world_model
from shared.geometry.polygons import to_shapely
from shared.runtime import LatestOnly, Service, ServiceContext

__all__ = ["GeometryService", "model_grid_conversion"]


class GeometryService(Service):
    name = "geometry"

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.cfg = settings.geometry
        self.map_only = self.cfg.map_only if self.cfg.map_only is not None else settings.camera_robot is None
        self.poses: SyncedPacket | None = None
        self.cycle = 0
        self.conversion = model_grid_conversion(settings)
        #: Stamp of the newest frame whose scene was taken: with several scene workers an
        #: older frame's scene can arrive after a newer one, and must not replace it. A
        #: stamp beyond the clock tolerance never moves it (`scene_admission`).
        self.newest_frame: float = -math.inf
        # The persistent world model (DESIGN rule 7; None only when switched off) and the
        # people tracked across accepted scenes (issue 12): services/geometry/decide.py.
        self.memory = GeometryMemory(world=new_world_model(self.cfg.map, self.conversion)
                                     if self.conversion.world_model.enabled else None)
        self._walls = [to_shapely(w) for w in self.cfg.map.walls]

    async def setup(self, ctx: ServiceContext) -> None:
        self.inbox: LatestOnly[SceneInterpretation | None] = LatestOnly(ctx, "scene")

        async def on_scene(interp: SceneInterpretation, raw: Message) -> None:
            now = ctx.clock.now()
            why = scene_admission(interp.frame.stamp, newest_frame=self.newest_frame, now=now,
                                  clock_tolerance_s=self.conversion.clock_tolerance_s)
            if why == "scene_from_future":
                # Refused here, before it can move the newest-frame mark (decide.py).
                await ctx.fail(why, detail=f"frame stamp is {interp.frame.stamp - now:.3f} s ahead of now",
                               cycle_id=interp.cycle_id, frame_stamp=interp.frame.stamp)
                return
            if why is not None:
                ctx.count(f"dropped.{why}")
                ctx.log.info(why, frame_seq=interp.frame.seq, frame_stamp=interp.frame.stamp,
                             newest_stamp=self.newest_frame)
                return
            self.newest_frame = interp.frame.stamp
            self.inbox.offer(interp)

        async def on_states(packet: SyncedPacket, raw: Message) -> None:
            self.poses = packet

        await ctx.subscribe(T.SCENE, on_scene, model=SceneInterpretation)
        await ctx.subscribe(T.SYNCED, on_states, model=SyncedPacket)

    async def run(self, ctx: ServiceContext) -> None:
        if self.map_only:
            ctx.spawn(self._map_ticks(ctx), "map_only")
        while True:
            interp = await self.inbox.take()
            await self.convert(ctx, interp)

    async def _map_ticks(self, ctx: ServiceContext) -> None:
        while True:
            await ctx.clock.sleep(1.0 / self.cfg.map_rate_hz)
            self.inbox.offer(None)

    async def convert(self, ctx: ServiceContext, interp: SceneInterpretation | None) -> None:
        if self.poses is None:
            ctx.count("rejected.no_robot_states")
            ctx.log.info("no_robot_states")
            return
        t_in = ctx.clock.now()
        self.cycle += 1
        frame_stamp = interp.frame.stamp if interp is not None else None
        out = decide_scene(
            self.memory, interp, poses={r: s.pose for r, s in self.poses.robots.items()},
            calibration=self.cfg.camera, robots=self.settings.robots, map_prior=self.cfg.map, settings=self.conversion,
            now=t_in, cycle_id=interp.cycle_id if interp is not None else self.cycle,
            walls=self._walls)
        self.memory = out.memory
        scene = out.result
        if isinstance(scene, GeometryRejection):
            await ctx.fail(scene.reason, detail=scene.detail, robots=list(scene.robots),
                           cycle_id=interp.cycle_id if interp else None, frame_stamp=frame_stamp or t_in)
            return
        if out.tracked:
            ctx.count("tracked_people", out.tracked)
        for item in out.items:
            # A detection placed along its viewing rays is kept, not dropped: say which.
            kept = item.reason.startswith("placed_along_rays:")
            ctx.count(f"{'placed_item' if kept else 'dropped_item'}.{item.reason}")
            ctx.log.info("item_placed_along_rays" if kept else "item_dropped", reason=item.reason, detail=str(item))
        base = interp.trace if interp is not None else self.poses.trace
        trace = base.mark("geometry_in", t_in).mark("geometry_out", ctx.clock.now())
        await ctx.publish(T.GEOMETRY, scene.model_copy(update={"trace": trace}))
