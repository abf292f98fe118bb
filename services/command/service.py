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
        #: When (monotonic clock) the last directive went to each robot since its last SAFE
        #: packet: the rate limit spaces out repeated HOLDs, never one that follows motion.
        self._last_directive: dict[str, float] = {}
        #: Events this service published about packets it has already sent (a SAFE decision
        #: it could not pass on: the HOLD went out with it), to tell them from its refusals.
        self._sent_with_packet: set[tuple[str, int | None, tuple[str, ...]]] = set()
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
            reason = packet.reason.split(":", 1)[0]
            if len(self._sent_with_packet) > 1000:  # their echoes were lost: forget, never grow
                self._sent_with_packet.clear()
            self._sent_with_packet.add((reason, decision.cycle_id, (decision.robot_id,)))
            await ctx.fail(reason, detail=packet.reason, cycle_id=decision.cycle_id, robots=[decision.robot_id])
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
            key = (event.reason, event.cycle_id, tuple(event.robots))
            if key in self._sent_with_packet:
                self._sent_with_packet.discard(key)
                return  # about a packet already sent, with its HOLD
            # Otherwise one of our inputs could not be used (an unparseable or truncated
            # decision, a handler error): that decision may have been a HOLD, so every
            # robot it could concern is held, as for any other gate's failure.
        now, mono = ctx.clock.now(), ctx.clock.monotonic()
        for robot_id in event.robots or list(self.settings.robots):
            if robot_id not in self.settings.robots:
                continue
            last = self._last_directive.get(robot_id)
            if last is not None and 0.0 <= mono - last < 1.0 / self.cfg.directive_rate_hz:
                ctx.count("directive_rate_limited")
                continue
            self._last_directive[robot_id] = mono
            await self._send(ctx, directive(event, robot_id, now=now, seq=self._next_seq(robot_id), cfg=self.cfg,
                                                  epoch=self.epoch))

    async def _send(self, ctx: ServiceContext, packet: CommandPacket) -> None:
        ctx.count(f"commands.{packet.sigma.value.lower()}")
        if packet.sigma is Sigma.SAFE:
            self._last_directive.pop(packet.robot_id, None)  # the next failure's HOLD goes out at once
        if self._key is not None:  # last step: the signature covers every other field
            packet = sign(packet, self._key)
        await ctx.publish(T.command(packet.robot_id), packet)
