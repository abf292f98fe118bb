"""Gate 4 wiring: at every synced packet, verify each robot and publish its Decision.

Inputs: synced packets (cycle rate), the latest geometric scene and proposal, failure
events that invalidate the scene, and each robot's telemetry stamps and command echoes
(its clock offset bounds, shared/clock_offset.py). Robots are verified one after another
in configuration order against the ledger of every command this gate approved that may
still be executing (not the bus echo of the commands: a lost HOLD cannot shrink it); a
robot approved earlier in the cycle is in the ledger for the next ones.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from shapely.ops import unary_union

from contracts import (
    Decision,
    DecisionLabel,
    FailureEvent,
    GeometricScene,
    LatencyTrace,
    Odometry,
    Proposal,
    RobotState,
    Sigma,
    SyncedPacket,
    SyncedRobotState,
)
from contracts import topics as T
from services.reach.decide import (
    ClockView,
    CommandLedger,
    CycleInputs,
    LedgerEntry,
    RobotModel,
    RobotRequest,
    RobotSets,
    apply_reapproval_dwell,
    clock_reason,
    committed_after_approval,
    committed_tubes_for,
    decision_for,
    early_hold,
    others_of,
    prepare_robot,
    reach_config,
    refine_result,
    state_age_bound,
    steer_request,
)
from services.reach.stepwise import StepwiseInflation
from shared.bus import Message
from shared.clock_offset import ClockOffsetEstimator
from shared.geometry.polygons import to_shapely
from shared.limits import at_most
from shared.reach import (
    CompiledObstacles,
    GateResult,
    PlannedCandidates,
    StepwiseObstacles,
    Tube,
    compile_corridor,
    compile_obstacles,
    evaluate_candidates,
    plan_candidates,
)
from shared.runtime import Service, ServiceContext

if TYPE_CHECKING:
    from services.settings import Settings

#: Failure stages whose events are about the scene: they invalidate older scenes.
SCENE_STAGES = ("sync", "scene", "geometry")


@dataclass
class TeamCycle:
    """One cycle's inputs before the engine runs (ReachService.prepare_cycle)."""

    now: float
    states: dict[str, SyncedRobotState]
    latency: dict[str, float]
    executing: dict[str, list[LedgerEntry]]
    inputs: dict[str, CycleInputs] = field(default_factory=dict)
    #: Decisions that need no engine (held, or a proposal that asks for no motion).
    early: dict[str, Decision] = field(default_factory=dict)
    requests: dict[str, RobotRequest] = field(default_factory=dict)
    sets: dict[str, RobotSets] = field(default_factory=dict)


class ReachService(Service):
    name = "reach"

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.cfg = settings.reach
        conv = settings.geometry.conversion
        self.pedestrian_speed = conv.inflation.pedestrian_speed_mps
        self.pedestrian_accel = conv.tracking.accel_mps2 if conv.tracking.enabled else None
        self.robots = {rid: RobotModel(robot_id=rid, config=c) for rid, c in settings.robots.items()}
        self.offsets = {rid: ClockOffsetEstimator(window_s=self.cfg.clock_window_s,
                                                  drift_bound=self.cfg.clock_drift_bound)
                        for rid in settings.robots}
        self.ledger = CommandLedger({})
        self.scene: GeometricScene | None = None
        self.proposal: Proposal | None = None
        self.invalid: tuple[str, float] | None = None  # (reason, frame stamp)
        self._static_sets: dict[tuple[int, str], RobotSets] = {}
        self._inflation: dict[tuple[int, str], StepwiseInflation] = {}
        self.withheld: dict[str, tuple[float, DecisionLabel]] = {}
        # Per robot: when its last engine approval was made, and when one was last cut
        # short (withheld by the gate within `commit_s` of it): `creep_after_cut_s`.
        self.approved_at: dict[str, float] = {}
        self.cut_short_at: dict[str, float] = {}

    async def setup(self, ctx: ServiceContext) -> None:
        await ctx.subscribe(T.GEOMETRY, self.on_scene, model=GeometricScene)
        await ctx.subscribe(T.PROPOSAL, self.on_proposal, model=Proposal)
        await ctx.subscribe(T.ALL_EVENTS, self.on_event, model=FailureEvent)
        # Telemetry for the clock-offset bounds and the ledger: the newest message of each
        # robot's topic is enough, and it must not queue behind the others (one FIFO per
        # broker connection: 8 robots' odometry and state ahead of every synced packet).
        # Sound: a sample handled later than it arrived only loosens its offset bound
        # (θ ≥ stamp − handling time ≥ stamp − arrival time), a skipped one only removes
        # an observation, and a state's last applied cycle only grows, so the ledger keeps
        # at least what the skipped states would have let it forget.
        await ctx.subscribe(T.ALL_ODOM, self.on_odom, model=Odometry, latest_only=True)
        await ctx.subscribe(T.ALL_STATE, self.on_robot_state, model=RobotState, latest_only=True)
        # Only the newest packet matters: one that arrives while a cycle is being decided
        # replaces any older one still waiting (counted), so no backlog builds up.
        await ctx.subscribe(T.SYNCED, self.on_packet, model=SyncedPacket, latest_only=True)

    async def on_scene(self, scene: GeometricScene, raw: Message) -> None:
        # A scene from the future would make every later real scene "older" for good.
        cam = scene.frame.robot_id if scene.frame is not None else None
        if not at_most(scene.observed_at, self.ctx.clock.now() + self._future_allowance(cam)):
            self.ctx.count("rejected.future_scene")
            self.ctx.log.warning("future_scene", observed_at=scene.observed_at, cycle_id=scene.cycle_id)
            return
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
        if event.stage != T.stage_of(raw.topic):
            # The broker ACL lets each service write only its own events topic; a payload
            # claiming another stage is refused, so no account can speak for another gate.
            self.ctx.count("rejected.event_stage_mismatch")
            return
        if event.stage not in SCENE_STAGES or event.frame_stamp is None:
            return
        if not at_most(event.frame_stamp, self.ctx.clock.now() + self._future_allowance(self.settings.camera_robot)):
            # It could never be cleared by a real scene: refuse it rather than hold forever.
            self.ctx.count("rejected.future_event")
            return
        if self.scene is None or event.frame_stamp > self.scene.observed_at:
            self.invalid = (event.reason, event.frame_stamp)

    def _future_allowance(self, robot_id: str | None) -> float:
        """How far a stamp on `robot_id`'s clock may lead the gate's: the configured bound
        plus the upper bound of that robot's clock offset (when estimated, never more
        than the largest offset the gate accepts at all)."""
        est = self.offsets.get(robot_id) if robot_id is not None else None
        bounds = est.bounds(self.ctx.clock.now()) if est is not None else None
        lead = bounds.high if bounds is not None and at_most(bounds.high, self.cfg.max_clock_offset_s) else 0.0
        return self.cfg.max_future_s + max(0.0, lead)

    def _estimator(self, robot_id: str, topic: str) -> ClockOffsetEstimator | None:
        est = self.offsets.get(robot_id)
        if est is None or T.robot_of(topic) != robot_id:
            self.ctx.count("rejected.clock_sample")
            return None
        return est

    async def on_odom(self, odom: Odometry, raw: Message) -> None:
        est = self._estimator(odom.robot_id, raw.topic)
        if est is not None:
            est.telemetry(odom.stamp, self.ctx.clock.now())

    async def on_robot_state(self, state: RobotState, raw: Message) -> None:
        est = self._estimator(state.robot_id, raw.topic)
        if est is None:
            return
        now = self.ctx.clock.now()
        est.telemetry(state.stamp, now)
        if state.last_cmd_t_k is not None and state.last_cmd_received is not None:
            est.echo(state.last_cmd_t_k, state.last_cmd_received, now)
        if state.last_applied_cycle is not None:
            self.ledger.applied(state.robot_id, state.last_applied_cycle)

    def clock_view(self, robot_id: str, state: SyncedRobotState, now: float) -> ClockView:
        """The robot's state stamp (its odometry, where the pose comes from) and offset
        bounds, and the bound of the clock the current scene was stamped on."""
        t_state = next((s.stamp for s in state.streams if s.stream == "odom"), None)
        if t_state is None:
            t_state = min(s.stamp for s in state.streams) if state.streams else float("nan")
        shift: float | None = 0.0
        if self.scene is not None and self.scene.frame is not None:
            cam = self.offsets.get(self.scene.frame.robot_id)
            cam_bounds = cam.bounds(now) if cam is not None else None
            shift = cam_bounds.high if cam_bounds is not None else None
        return ClockView(t_state=t_state, bounds=self.offsets[robot_id].bounds(now), scene_shift=shift)

    def robot_sets(self, robot_id: str, now: float, *, steps: int | None = None,
                   scene_shift: float = 0.0) -> RobotSets | None:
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
            return dataclasses.replace(
                cached, obstacles=self._inflation[key].at(now, steps or self.cfg.steps, scene_shift))
        rc = scene.robots[robot_id]
        members = [o for o in scene.obstacles if o.obstacle_id in rc.inflated]
        ids = tuple(o.obstacle_id for o in members)
        if dynamic:
            self._inflation[key] = StepwiseInflation(
                members, rc, pedestrian_speed=self.pedestrian_speed, dt=self.cfg.dt,
                band_steps=-(-self.cfg.steps // self.cfg.dynamic_bands), accel=self.pedestrian_accel)
            obstacles: CompiledObstacles | StepwiseObstacles = self._inflation[key].at(
                now, steps or self.cfg.steps, scene_shift)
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
        """One gate cycle for the team, at one instant (see :meth:`prepare_cycle`).

        The cycle's tubes are computed once (issue 16): every robot's committed tube, and
        every verified robot's candidate tubes, in as few batches as their shapes allow.
        Robots are then evaluated one after another in configuration order; an approval
        puts the robot's new command in the ledger and its verified tube in place of its
        committed tube before the next robot is evaluated."""
        ctx = self.ctx
        cycle = self.prepare_cycle(packet)
        early, now = cycle.early, cycle.now
        committed: dict[str, list[Tube]] = {}
        planned: dict[str, PlannedCandidates] = {}
        try:
            committed, planned = self.plan_tubes(cycle)
        except Exception as exc:
            for rid in cycle.requests:
                early[rid] = self._gate_error(packet, rid, cycle.inputs[rid], exc)
        for rid, model in self.robots.items():
            decision, result = early.get(rid), None
            if decision is None:
                try:
                    others = others_of(rid, committed)
                    result = evaluate_candidates(planned[rid], cycle.sets[rid].obstacles, cycle.sets[rid].corridor,
                                                 others, reach_config(self.cfg))
                    result, note = refine_result(cycle.inputs[rid], cycle.requests[rid], model, cycle.sets[rid],
                                                 result, others, self.cfg)
                    decision = decision_for(cycle.inputs[rid], cycle.requests[rid], cycle.sets[rid], result,
                                            self.cfg, note)
                except Exception as exc:
                    decision, result = self._gate_error(packet, rid, cycle.inputs[rid], exc), None
            if decision.reason.startswith("clock_offset") and not decision.label.moves:
                ctx.count("held.clock_offset")
            if not decision.label.moves:
                self.withheld[rid] = (decision.stamp, decision.label)  # the gate's verdict, before the dwell
            self._note_cut_short(rid, decision, result)
            decision = apply_reapproval_dwell(decision, self.withheld.get(rid), self.cfg)
            decision = decision.model_copy(update={"trace": decision.trace.mark("reach_out", ctx.clock.now())})
            if decision.sigma is Sigma.SAFE and decision.verified_until is not None and result is not None:
                # In the ledger before it is published: the next robot's η_int sees it,
                # and so does every later cycle until it expires, echo or no echo.
                self.ledger.approve(rid, (decision.u_safe.v, decision.u_safe.omega), decision.verified_until,
                                   decision.cycle_id)
                committed[rid] = committed_after_approval(
                    result, self.ledger.executing(rid, now), model, cycle.states[rid], now=now,
                    latency=cycle.latency[rid], cfg=self.cfg)
            ctx.count(f"decisions.{decision.label.value.lower()}")
            await ctx.publish(T.decision(rid), decision)

    def _note_cut_short(self, rid: str, decision: Decision, result: GateResult | None) -> None:
        """Track approvals the gate itself withdraws at once (`creep_after_cut_s`): an
        engine verdict that withholds within `commit_s` of the robot's last approval, for
        the static scene (corridor or static obstacles; not another robot or a person,
        whose sets move: creeping there only stutters, as S3 showed)."""
        if result is None:
            return
        if decision.label.moves and decision.sigma is Sigma.SAFE:
            self.approved_at[rid] = decision.stamp
        elif (not decision.label.moves and result.decision != "SAFE" and not decision.dynamic_scene
              and result.reason.startswith(("corridor_exit", "obstacle_intersection"))
              and at_most(decision.stamp - self.approved_at.get(rid, -math.inf), self.cfg.commit_s or 0.0)):
            self.cut_short_at[rid] = decision.stamp

    def prepare_cycle(self, packet: SyncedPacket) -> TeamCycle:
        """Everything of one cycle that comes before the tubes, at one instant `now`: every
        robot's tubes, scene age and ledger are taken at it, so they agree (a decision
        published later only finds its robot further along a tube that already covers the
        inputs it may apply meanwhile). Robots that cannot be verified get their Decision
        here (`early`); the others a request to the engine."""
        ctx = self.ctx
        now = ctx.clock.now()
        states = {rid: st for rid, st in packet.robots.items() if rid in self.robots}
        views = {rid: self.clock_view(rid, st, now) for rid, st in states.items()}
        # Largest age of each robot's state on the server clock (for the initial-set growth
        # and the others' tubes); a robot whose clock cannot be placed is held below.
        latency = {rid: (state_age_bound(v, now) if clock_reason(v, now, self.cfg) is None else 0.0)
                   + self.cfg.delivery_allowance_s for rid, v in views.items()}
        unplaced = [rid for rid, v in views.items() if clock_reason(v, now, self.cfg) is not None]
        missing = [rid for rid in self.robots if rid not in states]
        cycle = TeamCycle(now=now, states=states, latency=latency,
                          executing={rid: self.ledger.executing(rid, now) for rid in self.robots})
        trace = packet.trace.merge(self._scene_trace()).mark("reach_in", now)
        for rid, model in self.robots.items():
            state = states.get(rid)
            hold = early_hold(rid, state, missing=missing, unplaced=unplaced)
            if state is None:
                assert hold is not None  # (a robot the packet lacks is always held)
                for counter in hold.counters:
                    ctx.count(counter)
                cycle.early[rid] = self._held(packet, rid, now, packet.trace.marks.get("sensor", packet.stamp),
                                              trace, hold.reason)
                continue
            view = views[rid]
            inp = CycleInputs(cycle_id=packet.cycle_id, now=now, sensor_stamp=self._sensor_stamp(view, packet),
                              state=state, scene=self.scene,
                              scene_invalid=self.invalid[0] if self.invalid else None, proposal=self.proposal,
                              trace=trace, clock=view, executing=tuple(e.u for e in cycle.executing[rid]))
            cycle.inputs[rid] = inp
            if hold is not None:
                for counter in hold.counters:
                    ctx.count(counter)
                cycle.early[rid] = self._held(packet, rid, now, inp.sensor_stamp, trace, hold.reason)
                continue
            try:
                sets = self.robot_sets(rid, now, steps=model.max_tube_steps(state, self.cfg),
                                       scene_shift=view.scene_shift or 0.0)
                prepared = prepare_robot(inp, model, sets, self.cfg, latency=latency[rid])
            except Exception as exc:
                cycle.early[rid] = self._gate_error(packet, rid, inp, exc)
                continue
            if isinstance(prepared, Decision):
                cycle.early[rid] = prepared
            else:
                assert sets is not None
                cycle.requests[rid], cycle.sets[rid] = prepared, sets
        return cycle

    def plan_tubes(self, cycle: TeamCycle) -> tuple[dict[str, list[Tube]], dict[str, PlannedCandidates]]:
        """The cycle's committed tubes (every robot) and candidate tubes (robots to verify)."""
        if not cycle.requests:
            return {}, {}
        committed = committed_tubes_for(self.robots, cycle.states, cycle.executing, now=cycle.now,
                                        latency=cycle.latency, cfg=self.cfg)
        for rid, request in cycle.requests.items():
            request = steer_request(request, self.robots[rid], cycle.sets[rid], others_of(rid, committed), self.cfg)
            if at_most(cycle.now - self.cut_short_at.get(rid, -math.inf), self.cfg.creep_after_cut_s):
                request = dataclasses.replace(request, creep_first=True)
            cycle.requests[rid] = request
        planned = plan_candidates([r.engine_request() for r in cycle.requests.values()], reach_config(self.cfg),
                                  t_now=cycle.now)
        return committed, dict(zip(cycle.requests, planned, strict=True))

    def _held(self, packet: SyncedPacket, rid: str, now: float, sensor: float, trace: LatencyTrace,
              reason: str) -> Decision:
        """HOLD before the engine is asked (the reason names what is missing)."""
        return Decision(cycle_id=packet.cycle_id, robot_id=rid, stamp=now, sensor_stamp=sensor,
                        label=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, verdict=None, reason=reason, trace=trace)

    def _gate_error(self, packet: SyncedPacket, rid: str, inp: CycleInputs, exc: Exception) -> Decision:
        # A bug or a malformed scene must still end in an explicit HOLD for this robot.
        self.ctx.count("rejected.gate_error")
        self.ctx.log.error("gate_error", robot_id=rid, cycle_id=packet.cycle_id, exc_info=exc)
        return self._held(packet, rid, inp.now, inp.sensor_stamp, inp.trace, f"gate_error:{type(exc).__name__}")

    def _sensor_stamp(self, view: ClockView, packet: SyncedPacket) -> float:
        """Earliest server time of the robot's state the decision uses (T_total starts
        here). The scene's age is not in T_total since issue 12: it is bounded by the
        scene's validity instead (no tube step may end after `expires_at`, and every set
        is inflated for its age: DESIGN rule 2). Unplaceable clocks fall back to the
        packet's sensor mark."""
        fallback = packet.trace.marks.get("sensor", packet.stamp)
        if view.bounds is None:
            return fallback
        return view.state_earliest()

    def _scene_trace(self) -> LatencyTrace:
        marks = {}
        model = {}
        if self.scene is not None:
            marks.update({k: v for k, v in self.scene.trace.marks.items() if k.startswith(("vlm", "geometry"))})
            model.update({k: v for k, v in self.scene.trace.model.items() if k.startswith("vlm")})
        if self.proposal is not None:
            marks.update({k: v for k, v in self.proposal.trace.marks.items() if k.startswith("llm")})
            model.update({k: v for k, v in self.proposal.trace.model.items() if k.startswith("llm")})
        return LatencyTrace(marks=marks, model=model)
