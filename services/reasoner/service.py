"""Reasoner wiring: latest geometric scene + robot states → Proposal (advisory only).

A failed or invalid model answer becomes an explicit HOLD proposal and a FailureEvent;
the proposal never carries velocities, and the reach gate decides motion regardless.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from contracts import Action, GeometricScene, Proposal, SyncedPacket
from contracts import topics as T
from services.reasoner.backends.base import (
    BackendError,
    ModelReply,
    ReasonerBackend,
    ReasonerContext,
)
from services.reasoner.decide import Refusal, parse_proposal
from shared.backend import warm_up
from shared.bus import Message
from shared.clock import within
from shared.runtime import LatestOnly, Service, ServiceContext

if TYPE_CHECKING:
    from services.settings import Settings


def make_backend(settings: Settings) -> ReasonerBackend:
    cfg = settings.reasoner
    if cfg.backend == "ollama":
        # lazy-import: only the configured backend is loaded
        from services.reasoner.backends.ollama import OllamaReasonerBackend

        return OllamaReasonerBackend(host=cfg.ollama_host, model=cfg.ollama_model, timeout_s=cfg.timeout_s,
                                     options=cfg.ollama_options(),
                                     radii={r: c.footprint_radius for r, c in settings.robots.items()},
                                     precedence=cfg.precedence_settings(),
                                     turns_in_place={r: c.max_curvature is None for r, c in settings.robots.items()},
                                     conflict_lookahead_m=cfg.conflict_lookahead_m,
                                     goal_tolerance_m=cfg.goal_tolerance_m)
    if cfg.backend == "optimistic":
        # lazy-import: only the configured backend is loaded
        from services.reasoner.backends.optimistic import OptimisticProposer

        return OptimisticProposer()
    # lazy-import: only the configured backend is loaded
    from services.reasoner.backends.rules import RuleReasoner

    return RuleReasoner(lookahead_m=cfg.lookahead_m, goal_tolerance_m=cfg.goal_tolerance_m,
                        radii={r: c.footprint_radius for r, c in settings.robots.items()},
                        precedence=cfg.precedence_settings(), conflict_lookahead_m=cfg.conflict_lookahead_m,
                        turns_in_place={r: c.max_curvature is None for r, c in settings.robots.items()})


class ReasonerService(Service):
    name = "reasoner"

    def __init__(self, settings: Settings, backend: ReasonerBackend | None = None) -> None:
        self.settings = settings
        self.cfg = settings.reasoner
        self.backend = backend if backend is not None else make_backend(settings)
        self.states: SyncedPacket | None = None
        self.goals = {r: c.goal for r, c in settings.robots.items() if c.goal is not None}

    async def setup(self, ctx: ServiceContext) -> None:
        self.inbox: LatestOnly[GeometricScene] = LatestOnly(ctx, "scene")

        async def on_scene(scene: GeometricScene, raw: Message) -> None:
            self.inbox.offer(scene)

        async def on_states(packet: SyncedPacket, raw: Message) -> None:
            self.states = packet

        await ctx.subscribe(T.GEOMETRY, on_scene, model=GeometricScene)
        await ctx.subscribe(T.SYNCED, on_states, model=SyncedPacket)

    async def run(self, ctx: ServiceContext) -> None:
        await self.warm_up(ctx)
        while True:
            scene = await self.inbox.take()
            await self.propose(ctx, scene)

    async def warm_up(self, ctx: ServiceContext) -> None:
        await warm_up(ctx, self.backend, enabled=self.cfg.warm_up, timeout_s=self.cfg.warm_up_timeout_s)

    async def propose(self, ctx: ServiceContext, scene: GeometricScene) -> None:
        if self.states is None:
            await self._hold(ctx, scene, "no_robot_states", "no synced packet received yet")
            return
        goals = dict(self.goals)
        if scene.goal is not None:
            goals = {r: goals.get(r, scene.goal.point) for r in self.settings.robots}
        context = ReasonerContext(scene=scene, robots=dict(self.states.robots), goals=goals)
        t_in = ctx.clock.now()
        # A proposal about a scene that has expired by the time it arrives is not used by
        # the reach gate: the call is given no longer than the scene has left.
        budget = min(self.cfg.timeout_s, scene.expires_at - t_in)
        if not budget > 0:
            await self._hold(ctx, scene, "scene_expired", f"scene expired {t_in - scene.expires_at:.3f} s ago")
            return

        async def answer() -> str | dict[str, Any] | ModelReply:
            raw = await self.backend.propose(context)
            if self.cfg.extra_latency_s:
                await ctx.clock.sleep(self.cfg.extra_latency_s)
            return raw

        try:
            raw = await within(ctx.clock, answer(), budget)
        except TimeoutError:
            await self._hold(ctx, scene, "timeout", f"no proposal within {budget:.3f} s (reasoner.timeout_s="
                                                    f"{self.cfg.timeout_s:g}, or the scene's remaining life)")
            return
        except BackendError as exc:
            await self._hold(ctx, scene, exc.reason, exc.detail)
            return
        except Exception as exc:  # a backend bug is a failed proposal, not a dead gate
            await self._hold(ctx, scene, "backend_failure", f"{type(exc).__name__}: {str(exc)[:300]}")
            return
        durations: dict[str, float] = {}
        if isinstance(raw, ModelReply):
            durations = raw.durations
            raw = raw.text
        try:
            parsed = parse_proposal(raw, list(self.settings.robots))
        except Exception as exc:  # whatever the reply, a HOLD proposal, never a dead loop
            parsed = Refusal("schema_invalid", f"{type(exc).__name__}: {str(exc)[:300]}")
        if isinstance(parsed, Refusal):
            await self._hold(ctx, scene, parsed.reason, parsed.detail)
            return
        trace = scene.trace.mark("llm_in", t_in).mark("llm_out", ctx.clock.now()).with_model("llm", durations)
        await ctx.publish(T.PROPOSAL, Proposal(
            cycle_id=scene.cycle_id, stamp=ctx.clock.now(), action=parsed.action, per_robot=parsed.per_robot,
            rationale=parsed.rationale, backend=self.backend.name, scene_cycle_id=scene.cycle_id,
            view_targets=parsed.view_targets, trace=trace))

    async def _hold(self, ctx: ServiceContext, scene: GeometricScene, reason: str, detail: str) -> None:
        await ctx.fail(reason, detail=detail, cycle_id=scene.cycle_id)
        await ctx.publish(T.PROPOSAL, Proposal(
            cycle_id=scene.cycle_id, stamp=ctx.clock.now(), action=Action.HOLD, rationale=f"{reason}: {detail}"[:400],
            backend=self.backend.name, scene_cycle_id=scene.cycle_id, trace=scene.trace))
