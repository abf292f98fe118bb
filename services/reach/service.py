"""Gate 4 wiring: at every synced packet, verify each robot and publish its Decision.

Inputs: synced packets (cycle rate), the latest geometric scene and proposal, failure
events that invalidate the scene, and the command stream (what each robot may still be
executing). Robots are verified one after another in configuration order; a robot
approved earlier in the cycle is part of the inter-robot check of the next ones.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from shapely.ops import unary_union

from contracts import (
    CommandPacket,
    Decision,
    DecisionLabel,
    FailureEvent,
    GeometricScene,
    Proposal,
    Sigma,
    SyncedPacket,
)
from contracts import topics as T
from services.reach.decide import (
    CycleInputs,
    RobotModel,
    RobotSets,
    apply_reapproval_dwell,
    decide_robot,
    others_tubes,
)
from services.reach.stepwise import StepwiseInflation
from shared.bus import Message
from shared.geometry.polygons import to_shapely
from shared.reach import CompiledObstacles, StepwiseObstacles, compile_corridor, compile_obstacles
from shared.runtime import Service, ServiceContext

if TYPE_CHECKING:
    from shared.settings import Settings

#: Failure stages whose events are about the scene: they invalidate older scenes.
SCENE_STAGES = ("sync", "scene", "geometry")


class ReachService(Service):
    name = "reach"

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.cfg = settings.reach
        conv = settings.geometry.conversion
        self.pedestrian_speed = conv.inflation.pedestrian_speed_mps
        self.robots = {
            rid: RobotModel(robot_id=rid, footprint_radius=c.footprint_radius, v_max=c.v_max,
                            omega_max=c.omega_max, v_cruise=c.v_cruise, dv=c.dv, domega=c.domega,
                            disturbance=c.disturbance, goal=c.goal, max_curvature=c.max_curvature)
            for rid, c in settings.robots.items()
        }
        self.scene: GeometricScene | None = None
        self.proposal: Proposal | None = None
        self.invalid: tuple[str, float] | None = None  # (reason, frame stamp)
        self.commands: dict[str, CommandPacket] = {}
        self._static_sets: dict[tuple[int, str], RobotSets] = {}
        self._inflation: dict[tuple[int, str], StepwiseInflation] = {}
        self.withheld: dict[str, tuple[float, DecisionLabel]] = {}

    async def setup(self, ctx: ServiceContext) -> None:
        await ctx.subscribe(T.GEOMETRY, self.on_scene, model=GeometricScene)
        await ctx.subscribe(T.PROPOSAL, self.on_proposal, model=Proposal)
        await ctx.subscribe(T.ALL_EVENTS, self.on_event, model=FailureEvent)
        await ctx.subscribe(T.ALL_COMMANDS, self.on_command, model=CommandPacket)
        await ctx.subscribe(T.SYNCED, self.on_packet, model=SyncedPacket)

    async def on_scene(self, scene: GeometricScene, raw: Message) -> None:
        if self.scene is not None and scene.observed_at < self.scene.observed_at:
            self.ctx.count("rejected.older_scene")
            return
        self.scene = scene
        self._static_sets.clear()
        self._inflation.clear()
        if self.invalid is not None and scene.observed_at >= self.invalid[1]:
            self.invalid = None

    async def on_proposal(self, proposal: Proposal, raw: Message) -> None:
        self.proposal = proposal

    async def on_event(self, event: FailureEvent, raw: Message) -> None:
        if event.stage not in SCENE_STAGES or event.frame_stamp is None:
            return
        if self.scene is None or event.frame_stamp > self.scene.observed_at:
            self.invalid = (event.reason, event.frame_stamp)

    async def on_command(self, pkt: CommandPacket, raw: Message) -> None:
        if pkt.sigma is Sigma.SAFE:
            self.commands[pkt.robot_id] = pkt
        else:
            self.commands.pop(pkt.robot_id, None)

    def _executing(self, now: float, approved: dict[str, tuple[float, float]]) -> dict[str, list[tuple[float, float]]]:
        out: dict[str, list[tuple[float, float]]] = {}
        for rid, pkt in self.commands.items():
            if 0.0 <= now - pkt.t_k <= pkt.T_valid:
                out.setdefault(rid, []).append((pkt.u_safe.v, pkt.u_safe.omega))
        for rid, u in approved.items():
            out.setdefault(rid, []).append(u)
        return out

    def robot_sets(self, robot_id: str, now: float) -> RobotSets | None:
        scene = self.scene
        if scene is None or robot_id not in scene.robots:
            return None
        key = (scene.cycle_id, robot_id)
        cached = self._static_sets.get(key)
        dynamic = any(o.dynamic for o in scene.obstacles)
        if cached is not None:
            if not dynamic:
                return cached
            # Only the dynamic obstacles' growth depends on `now` (rule 2).
            return dataclasses.replace(cached, obstacles=self._inflation[key].at(now))
        rc = scene.robots[robot_id]
        members = [o for o in scene.obstacles if o.obstacle_id in rc.inflated]
        ids = tuple(o.obstacle_id for o in members)
        if dynamic:
            self._inflation[key] = StepwiseInflation(
                members, rc, pedestrian_speed=self.pedestrian_speed, dt=self.cfg.dt, steps=self.cfg.steps,
                bands=self.cfg.dynamic_bands)
            obstacles: CompiledObstacles | StepwiseObstacles = self._inflation[key].at(now)
        else:
            obstacles = compile_obstacles([to_shapely(rc.inflated[o.obstacle_id]) for o in members])
        corridor_shape = None
        corridor = None
        if rc.corridor is not None:
            parts = rc.corridor if isinstance(rc.corridor, list) else [rc.corridor]
            corridor_shape = unary_union([to_shapely(p) for p in parts])
            if not corridor_shape.is_empty:
                corridor = compile_corridor(corridor_shape)
        sets = RobotSets(obstacles=obstacles, obstacle_ids=ids, corridor=corridor,
                         raw_footprints=tuple(to_shapely(o.footprint) for o in scene.obstacles),
                         corridor_shape=corridor_shape if corridor is not None else None)
        self._static_sets[key] = sets
        return sets

    async def on_packet(self, packet: SyncedPacket, raw: Message) -> None:
        ctx = self.ctx
        t_in = ctx.clock.now()
        sensor = packet.trace.marks.get("sensor", packet.stamp)
        latency = max(0.0, t_in - sensor) + self.cfg.delivery_allowance_s
        approved: dict[str, tuple[float, float]] = {}
        for rid, model in self.robots.items():
            state = packet.robots.get(rid)
            if state is None:
                ctx.count("rejected.robot_missing_from_packet")
                continue
            now = ctx.clock.now()
            inp = CycleInputs(cycle_id=packet.cycle_id, now=now, sensor_stamp=sensor, state=state,
                              scene=self.scene, scene_invalid=self.invalid[0] if self.invalid else None,
                              proposal=self.proposal, trace=packet.trace.merge(self._scene_trace()).mark("reach_in", t_in))
            try:
                others = others_tubes(rid, self.robots, packet.robots, self._executing(now, approved),
                                      now=now, latency=latency, cfg=self.cfg)
                decision, _ = decide_robot(inp, model, self.robot_sets(rid, now), others, self.cfg,
                                           latency=latency)
            except Exception as exc:
                # A bug or a malformed scene must still end in an explicit HOLD for this robot.
                ctx.count("rejected.gate_error")
                ctx.log.exception("gate_error", robot_id=rid, cycle_id=packet.cycle_id)
                decision = Decision(cycle_id=packet.cycle_id, robot_id=rid, stamp=now, sensor_stamp=sensor,
                                    label=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, verdict=None,
                                    reason=f"gate_error:{type(exc).__name__}", trace=inp.trace)
            if not decision.label.moves:
                self.withheld[rid] = (decision.stamp, decision.label)  # the gate's verdict, before the dwell
            decision = apply_reapproval_dwell(decision, self.withheld.get(rid), self.cfg)
            decision = decision.model_copy(update={"trace": decision.trace.mark("reach_out", ctx.clock.now())})
            if decision.sigma is Sigma.SAFE:
                approved[rid] = (decision.u_safe.v, decision.u_safe.omega)
            ctx.count(f"decisions.{decision.label.value.lower()}")
            await ctx.publish(T.decision(rid), decision)

    def _scene_trace(self):
        from contracts import LatencyTrace

        marks = {}
        if self.scene is not None:
            marks.update({k: v for k, v in self.scene.trace.marks.items() if k.startswith(("vlm", "geometry"))})
        if self.proposal is not None:
            marks.update({k: v for k, v in self.proposal.trace.marks.items() if k.startswith("llm")})
        return LatencyTrace(marks=marks)
