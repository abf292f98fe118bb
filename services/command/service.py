"""Gate 5 wiring: decisions and failure events → robot-specific command packets.

The only publisher of `reachgate/robots/<id>/cmd`. Never publishes motion without a SAFE,
fresh decision for that very robot; every other path publishes zero velocity.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from contracts import CommandPacket, Decision, FailureEvent, Sigma
from contracts import topics as T
from services.command.decide import CommandLimits, compose, directive
from shared.bus import Message
from shared.runtime import Service, ServiceContext
from shared.signing import load_signing_key, sign

if TYPE_CHECKING:
    from services.settings import Settings


class CommandService(Service):
    name = "command"

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.cfg = settings.command
        self.seq: dict[str, int] = {r: 0 for r in settings.robots}
        self.limits = {r: CommandLimits(v_max=c.v_max, omega_max=c.omega_max) for r, c in settings.robots.items()}
        self._last_directive: dict[str, float] = {}
        self.epoch = 0
        # Loaded at start-up: a missing or wrong key file stops the service with its name.
        self._key = load_signing_key(self.cfg.signing_key_file) if self.cfg.signing_key_file else None

    async def setup(self, ctx: ServiceContext) -> None:
        # One epoch per run, growing across restarts (milliseconds of the deployment
        # clock at start): robots order packets by (epoch, seq).
        self.epoch = max(0, int(ctx.clock.now() * 1000.0))
        await ctx.subscribe(T.ALL_DECISIONS, self.on_decision, model=Decision)
        await ctx.subscribe(T.ALL_EVENTS, self.on_event, model=FailureEvent)

    def _next_seq(self, robot_id: str) -> int:
        self.seq[robot_id] += 1
        return self.seq[robot_id]

    async def on_decision(self, decision: Decision, raw: Message) -> None:
        ctx = self.ctx
        if decision.robot_id not in self.settings.robots:
            ctx.count("rejected.unknown_robot")
            ctx.log.warning("unknown_robot", robot_id=decision.robot_id)
            return
        packet = compose(decision, now=ctx.clock.now(), seq=self._next_seq(decision.robot_id), cfg=self.cfg,
                         limits=self.limits[decision.robot_id], epoch=self.epoch)
        if decision.sigma is Sigma.SAFE and packet.sigma is not Sigma.SAFE:
            await ctx.fail(packet.reason.split(":", 1)[0], detail=packet.reason, cycle_id=decision.cycle_id,
                           robots=[decision.robot_id])
        await self._send(ctx, packet)

    async def on_event(self, event: FailureEvent, raw: Message) -> None:
        ctx = self.ctx
        if event.stage != T.stage_of(raw.topic):
            # Each service may write only its own events topic (broker ACL): a payload
            # claiming another stage speaks for a gate it is not.
            ctx.count("rejected.event_stage_mismatch")
            ctx.log.warning("event_refused", reason="event_stage_mismatch", topic=raw.topic, stage=event.stage)
            return
        if event.stage == "command":
            return  # our own events: the packet was already sent
        now = ctx.clock.now()
        for robot_id in event.robots or list(self.settings.robots):
            if robot_id not in self.settings.robots:
                continue
            last = self._last_directive.get(robot_id, -1e9)
            if now - last < 1.0 / self.cfg.directive_rate_hz:
                ctx.count("directive_rate_limited")
                continue
            self._last_directive[robot_id] = now
            await self._send(ctx, directive(event, robot_id, now=now, seq=self._next_seq(robot_id), cfg=self.cfg,
                                                  epoch=self.epoch))

    async def _send(self, ctx: ServiceContext, packet: CommandPacket) -> None:
        ctx.count(f"commands.{packet.sigma.value.lower()}")
        if self._key is not None:  # last step: the signature covers every other field
            packet = sign(packet, self._key)
        await ctx.publish(T.command(packet.robot_id), packet)
