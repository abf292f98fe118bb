"""Gate 4 wiring: at every synced packet, verify each robot and publish its Decision.

Inputs: synced packets (cycle rate), the latest geometric scene and proposal, failure
events that invalidate the scene, and each robot's state stamps and command echoes (its
clock offset bounds, shared/clock_offset.py). What the gate decides, and keeps between
packets, is `decide.TeamGate` (pure: every time is an argument); this module subscribes,
reads the clock, counts, logs and publishes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from contracts import FailureEvent, GeometricScene, Proposal, RobotState, SyncedPacket
from contracts import topics as T
from services.agent.settings import AgentSettings
from services.reach.decide import TeamCycle, TeamGate
from shared.bus import Message
from shared.runtime import Service, ServiceContext

if TYPE_CHECKING:
    from services.settings import Settings


class ReachService(Service):
    name = "reach"

    def __init__(self, settings: Settings, *, earlier_commands_s: float | None = None) -> None:
        """`earlier_commands_s` (`TeamGate`): how long a command approved before this
        instance started may still move a robot. Default: the longest validity a robot
        agent accepts (`AgentSettings.t_valid_max`), since this may be a restart and the
        new ledger does not hold what the last instance approved. 0 only where no command
        can exist that this instance did not approve (the simulated lab's agents start
        with it)."""
        self.settings = settings
        self.cfg = settings.reach
        conv = settings.geometry.conversion
        self.gate = TeamGate(settings.robots, settings.reach, pedestrian_speed=conv.inflation.pedestrian_speed_mps,
                             pedestrian_accel=conv.tracking.accel_mps2 if conv.tracking.enabled else None,
                             camera_robot=settings.camera_robot,
                             earlier_commands_s=(AgentSettings().t_valid_max if earlier_commands_s is None
                                                 else earlier_commands_s))

    async def setup(self, ctx: ServiceContext) -> None:
        if self.gate.earlier_commands_s > 0.0:
            ctx.log.info("startup_hold", earlier_commands_s=self.gate.earlier_commands_s,
                         why="a command an earlier instance approved may still run: every robot is held "
                             "(held.startup_hold) until its state was measured after those expired")
        await ctx.subscribe(T.GEOMETRY, self.on_scene, model=GeometricScene)
        await ctx.subscribe(T.PROPOSAL, self.on_proposal, model=Proposal)
        await ctx.subscribe(T.ALL_EVENTS, self.on_event, model=FailureEvent)
        # Robot states for the clock-offset bounds (stamp and command echo) and the ledger;
        # the newest of each robot's topic is enough. Not odometry: the sync gate reads it,
        # and here its 60 Hz per robot only added stamps to a bound that the 10 Hz states
        # already make (S1-S4 decide the same without it) while it queued in front of every
        # synced packet on this connection's one FIFO: with 8 robots sync_out → reach_in
        # grew to 1.7 s (p50, `bench load`), 42 ms without it.
        # Sound: a sample handled later than it arrived only loosens its offset bound
        # (θ ≥ stamp − handling time ≥ stamp − arrival time), a skipped one only removes
        # an observation, and a state's last applied cycle only grows, so the ledger keeps
        # at least what the skipped states would have let it forget.
        await ctx.subscribe(T.ALL_STATE, self.on_robot_state, model=RobotState, latest_only=True)
        # Only the newest packet matters: one that arrives while a cycle is being decided
        # replaces any older one still waiting (counted), so no backlog builds up.
        await ctx.subscribe(T.SYNCED, self.on_packet, model=SyncedPacket, latest_only=True)

    async def on_scene(self, scene: GeometricScene, raw: Message) -> None:
        refused = self.gate.scene_arrived(scene, self.ctx.clock.now())
        if refused is not None:
            self.ctx.count(f"rejected.{refused}")
            if refused == "future_scene":
                self.ctx.log.warning("future_scene", observed_at=scene.observed_at, cycle_id=scene.cycle_id)
            return
        self.gate.compile_scene_sets()

    async def on_proposal(self, proposal: Proposal, raw: Message) -> None:
        refused = self.gate.proposal_arrived(proposal, self.ctx.clock.now())
        if refused is not None:
            self.ctx.count(f"rejected.{refused}")
            self.ctx.log.warning(refused, stamp=proposal.stamp, cycle_id=proposal.cycle_id)

    async def on_event(self, event: FailureEvent, raw: Message) -> None:
        refused = self.gate.event_arrived(event, T.stage_of(raw.topic), self.ctx.clock.now())
        if refused is not None:
            self.ctx.count(f"rejected.{refused}")

    async def on_robot_state(self, state: RobotState, raw: Message) -> None:
        if not self.gate.robot_state_arrived(state, T.robot_of(raw.topic), self.ctx.clock.now()):
            self.ctx.count("rejected.clock_sample")

    async def on_packet(self, packet: SyncedPacket, raw: Message) -> None:
        """One gate cycle for the team, at one instant (`TeamGate.prepare_cycle`). Each
        robot's Decision is published as soon as it is settled, before the next robot is
        verified against the ledger that now holds it."""
        ctx = self.ctx
        cycle = self.gate.prepare_cycle(packet, ctx.clock.now())
        committed, planned = self.gate.plan_tubes(cycle)
        self._report(cycle)
        for rid in self.gate.robots:
            decision, result = self.gate.verify(cycle, rid, committed, planned)
            decision = self.gate.settle(cycle, rid, decision, result, committed)
            self._report(cycle)
            decision = decision.model_copy(update={"trace": decision.trace.mark("reach_out", ctx.clock.now())})
            ctx.count(f"decisions.{decision.label.value.lower()}")
            await ctx.publish(T.decision(rid), decision)

    def _report(self, cycle: TeamCycle) -> None:
        counters, errors = cycle.drain()
        for name in counters:
            if name.startswith("rejected."):
                self.ctx.refused(name.removeprefix("rejected."))
            else:
                self.ctx.count(name)
        for rid, cycle_id, exc in errors:
            self.ctx.count("rejected.gate_error")
            self.ctx.log.error("gate_error", robot_id=rid, cycle_id=cycle_id, exc_info=exc)
