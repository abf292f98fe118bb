"""`reachgate sim` / `reachgate run`: the real services against the simulated lab.

Every service of the deployment (the same classes `reachgate serve` runs) and one
`RobotAgent` per robot are started over an in-memory broker in simulated time. Robots
are `SimulatedRobot`s of a `World`; each agent's bus client sits behind a simulated
network link. The driver advances the simulated clock from one timer deadline to the
next, stepping the world first and letting every service settle, so a run is faster
than real time with the embedded models and reproducible to the decision for a seed.

The recorder samples each decision cycle: the decision and command of every robot, the
ground truth (true pose, clearances, collisions, hazards) and a tube-soundness check of
the command each robot is executing. Ground truth never flows back into the services.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import importlib
import json
import math
import sys
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import LineString
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from contracts import (
    CommandPacket,
    Decision,
    FailureEvent,
    GeometricScene,
    SceneInterpretation,
    Sigma,
    SyncedPacket,
    decode_frame,
)
from contracts import topics as T
from services.agent.decide import CommandGuard, Outcome
from services.agent.service import RobotAgent, agent_will
from services.reach.decide import reach_config
from services.reach.service import ReachService
from services.scene.settings import SceneSettings
from services.settings import PublishRates, RobotConfig, Settings, in_flight_needed, longest_tube_s
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import OffsetClock, SimClock
from shared.geometry.convert import GeometrySettings, MapPrior
from shared.geometry.polygons import polygon_contract
from shared.logs import configure_logging
from shared.runtime import ServiceContext, offline_will, start_service, stop_service
from shared.sim.committed import (
    CommittedTubeLog,
    committed_soundness,
    shrink_mates,
    summarise_committed,
)
from shared.sim.dynamics import resolve_params
from shared.sim.linkbus import LinkBus
from shared.sim.network import Link
from shared.sim.notices import print_notices, run_notices
from shared.sim.people_bands import GateObservers, PeopleBandLog, people_band_soundness
from shared.sim.report import scenario_metrics, summary_table, write_outputs
from shared.sim.robots import SimulatedRobot, make_robots
from shared.sim.run import Run
from shared.sim.scenario import RobotSpec, Scenario, ScenarioError, load_scenario
from shared.sim.soundness import PendingRollout, rollout, summarise
from shared.sim.world import World, box_footprint, wall_footprint
from shared.stack import AGENTS_START_WITH_SERVICES, SERVICES, build_service

#: Model latencies of the simulated lab (s): the low ends of the paper's ranges
#: (Table 9: VLM 350-1200 ms, LLM 120-600 ms). The embedded backends are instant; the
#: services wait this long on the simulated clock, so scene age and staleness are real.
DEFAULT_VLM_LATENCY = 0.35
DEFAULT_LLM_LATENCY = 0.12


def map_prior(scenario: Scenario) -> MapPrior:
    """The site map a lab would configure, from the scenario's `map` section: walls (and
    closed doors), known-free floor, known furniture and hazards, and the goal door.
    Without a `map` section: walls only (nothing is free until a camera has seen it).
    What the map does not list comes from perception only."""
    spec = scenario.map
    walls: list[Any] = []
    if spec.walls:
        walls = [wall_footprint(w) for w in scenario.walls] + [LineString(d.segment).buffer(d.thickness / 2.0, cap_style="flat") for d in scenario.doors if not d.open]
    blocked = unary_union(walls) if walls else None
    known: list[Any] = []
    for poly in spec.known_free:
        area = ShapelyPolygon(poly).buffer(0)
        if blocked is not None:
            area = area.difference(blocked)
        known.extend(p for p in (area.geoms if hasattr(area, "geoms") else [area]) if p.area > 1e-6)
    objects = [o for o in scenario.objects if spec.known_objects == "all" or o.name in spec.known_objects]
    hazards = [h for h in scenario.hazards if spec.known_hazards == "all" or h.name in spec.known_hazards]
    door = scenario.goal_door
    goal = None
    if door is not None:
        (x0, y0), (x1, y1) = door.segment
        goal = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
    return MapPrior(
        walls=[polygon_contract(w.buffer(0)) for w in walls if w.area > 0],
        known_free=[polygon_contract(p) for p in known],
        obstacles=[(o.kind, polygon_contract(box_footprint(o.center, o.size, o.yaw))) for o in objects],
        hazards=[polygon_contract(ShapelyPolygon(h.polygon).buffer(0)) for h in hazards],
        goal=goal,
    )


def with_odom_noise(scenario: Scenario, sigma_xy: float) -> Scenario:
    """The scenario with every robot's odometry position σ set to `sigma_xy` (m): the
    scenario-wide `noise` and each robot's own `noise` override (`--odom-noise`)."""
    if not (math.isfinite(sigma_xy) and sigma_xy >= 0.0):
        raise ValueError(f"odom noise: expected a finite σ >= 0 in metres, got {sigma_xy!r}")
    noise = scenario.noise.model_copy(update={"odom_sigma_xy": float(sigma_xy)})
    robots = [r.model_copy(update={"noise": r.noise.model_copy(update={"odom_sigma_xy": float(sigma_xy)})})
              if r.noise is not None else r for r in scenario.robots]
    return scenario.model_copy(update={"noise": noise, "robots": robots})


def curvature_limit(robot: RobotSpec) -> float | None:
    """What a lab engineer would configure for a car-like robot: its steering limit
    tan(δ_max)/L, with 5 % margin. The gate never sees the simulator's internals."""
    if robot.platform != "svea":
        return None
    p = resolve_params(robot)
    return 0.95 * math.tan(p.steer_max) / p.wheelbase


def sim_settings(scenario: Scenario, *, vlm_latency: float = DEFAULT_VLM_LATENCY,
                 llm_latency: float = DEFAULT_LLM_LATENCY, reasoner: str = "rules") -> Settings:
    rates = PublishRates(**scenario.rates.model_dump())
    robots = {
        r.id: RobotConfig(platform=r.platform, camera=r.camera, footprint_radius=r.footprint_radius,
                          v_max=r.v_max, omega_max=r.omega_max, v_cruise=min(0.4, r.v_max),
                          goal=(float(r.goal[0]), float(r.goal[1])), rates=rates,
                          max_curvature=curvature_limit(r))
        for r in scenario.robots
    }
    cam = next((r for r in scenario.robots if r.camera), None)
    geometry: dict[str, Any] = {"map": map_prior(scenario)}
    if scenario.map.known_free_clears_people:
        # The scenario's site rule for people (its `map` section), as a lab would configure it.
        geometry["conversion"] = {"world_model": {"known_free_clears_people": True}}
    if cam is not None:
        geometry["camera"] = cam.camera_calibration
    tube = longest_tube_s(Settings(robots=robots))
    return Settings(
        robots=robots, geometry=geometry,
        sync={"rate_hz": scenario.rate_hz},
        scene={"backend": "pixels", "extra_latency_s": vlm_latency,
               **scene_pipeline(vlm_latency, 1.0 / rates.camera + 1.0 / scenario.rate_hz, tube)},
        reasoner={"backend": reasoner, "extra_latency_s": llm_latency},
    )


def scene_pipeline(vlm_latency: float, frame_allowance_s: float, tube_s: float = 0.0) -> dict[str, Any]:
    """What a lab would configure for a model this slow (the latency budget, services.settings): enough calls in
    flight that a fresh scene replaces the last while it can still carry a tube of
    `tube_s`, and a timeout above the latency. The scene expiry stays as configured
    (never lengthened to buy liveness)."""
    expiry = GeometrySettings().scene_expiry_s - tube_s
    need = in_flight_needed(vlm_latency, expiry, frame_allowance_s)
    out: dict[str, Any] = {"max_in_flight": min(need, 8) if need is not None else 1}
    default_timeout = SceneSettings().timeout_s
    if vlm_latency >= default_timeout:
        out["timeout_s"] = min(vlm_latency * 1.1, expiry - frame_allowance_s)
    return out


@dataclass
class ReceiptGuard(CommandGuard):
    """The agent's own guard (same limits and state), noting on the SIMULATED clock when
    it accepted each SAFE command.

    Ground truth for the full-horizon rollout only: the robot switches to a command when
    its guard accepts it, which the downlink's delay and loss decide."""

    receipts: dict[tuple[str, int], float] = field(default_factory=dict)
    sim_now: Callable[[], float] | None = None

    @classmethod
    def around(cls, guard: CommandGuard, receipts: dict[tuple[str, int], float],
               sim_now: Callable[[], float]) -> ReceiptGuard:
        own = {f.name: getattr(guard, f.name) for f in dataclasses.fields(guard)}
        return cls(**own, receipts=receipts, sim_now=sim_now)

    def on_packet(self, pkt: CommandPacket, now: float, mono: float) -> Outcome:
        outcome = super().on_packet(pkt, now, mono)
        if outcome.accepted and pkt.sigma is Sigma.SAFE:
            self.receipts.setdefault((self.robot_id, pkt.seq), self.sim_now() if self.sim_now else now)
        return outcome


def point_in_zonotope(p: tuple[float, float], center: tuple[float, float], gens: list[tuple[float, float]]) -> float:
    """Signed excess of p outside the 2-D zonotope (≤ 0: inside), exact facet test."""
    G = np.asarray(gens, dtype=float).reshape(-1, 2)
    d = np.asarray(p, dtype=float) - np.asarray(center, dtype=float)
    if len(G) == 0:
        return float(np.hypot(*d))
    normals = np.stack([-G[:, 1], G[:, 0]], axis=1)
    norms = np.linalg.norm(normals, axis=1)
    keep = norms > 1e-12
    if not keep.any():
        return float(np.hypot(*d))
    n = normals[keep] / norms[keep, None]
    h = np.abs(n @ G.T).sum(axis=1)
    return float(np.max(np.abs(n @ d) - h))


class Recorder:
    """Subscribes like any other client and samples ground truth once per cycle."""

    def __init__(self, run: Run, world: World, robots: dict[str, SimulatedRobot],
                 agents: dict[str, RobotAgent], keep_frames: int, frame_every: int = 1) -> None:
        self.run = run
        self.world = world
        self.robots = robots
        self.agents = agents
        self.keep_frames = keep_frames
        self.decisions: dict[str, Decision] = {}
        self.by_cycle: dict[tuple[str, int], Decision] = {}
        self.commands: dict[str, CommandPacket] = {}
        self.packet: SyncedPacket | None = None
        self.scene: GeometricScene | None = None
        self.new_decisions: dict[str, Decision] = {}
        self.new_commands: dict[str, list[CommandPacket]] = defaultdict(list)
        self._seen_events = 0
        self._frame_every = frame_every
        self._next_frame = 0
        #: SAFE commands with the true state at their issue time, rolled out after the run.
        self.pending: list[PendingRollout] = []
        #: (robot, seq) → decision cycle of every command packet seen.
        self.cmd_cycle: dict[tuple[str, int], int] = {}

    async def attach(self, bus: Any) -> None:
        await bus.start()
        await bus.subscribe(T.ALL_DECISIONS, self._decision)
        await bus.subscribe(T.ALL_COMMANDS, self._command)
        await bus.subscribe(T.GEOMETRY, self._scene)
        await bus.subscribe(T.SCENE, self._interp)
        await bus.subscribe(T.ALL_EVENTS, self._event)
        await bus.subscribe(T.SYNCED, self._packet)
        await bus.subscribe(T.SYNCED_FRAME, self._frame)
        self.bus = bus

    async def _decision(self, msg: Message) -> None:
        d = Decision.from_bytes(msg.payload)
        self.new_decisions[d.robot_id] = d
        self.by_cycle[(d.robot_id, d.cycle_id)] = d

    async def _command(self, msg: Message) -> None:
        c = CommandPacket.from_bytes(msg.payload)
        self.new_commands[c.robot_id].append(c)
        self.cmd_cycle[(c.robot_id, c.seq)] = c.cycle_id

    async def _scene(self, msg: Message) -> None:
        self.scene = GeometricScene.from_bytes(msg.payload)
        self.run.scenes.append(self.scene.to_dict())

    async def _interp(self, msg: Message) -> None:
        i = SceneInterpretation.from_bytes(msg.payload)
        self.run.interpretations.append({"cycle_id": i.cycle_id, "stamp": i.frame.stamp, "backend": i.backend,
                                         "objects": [o.to_dict() for o in i.scene.objects]})

    async def _event(self, msg: Message) -> None:
        self.run.events.append(FailureEvent.from_bytes(msg.payload).to_dict())

    async def _packet(self, msg: Message) -> None:
        self.packet = SyncedPacket.from_bytes(msg.payload)

    async def _frame(self, msg: Message) -> None:
        if self.keep_frames <= 0:
            return
        packet, jpeg = decode_frame(msg.payload, SyncedPacket)
        if packet.frame is None:
            return
        # Keep an evenly spread sample of frames for the overlay figures. Frames arrive on
        # every third cycle (10 Hz camera, 30 Hz sync), so keep the first one past each mark.
        if len(self.run.frames) < self.keep_frames and packet.cycle_id >= self._next_frame:
            self.run.frames.append((packet.frame.stamp, jpeg, {"packet": packet.to_dict()}))
            self._next_frame = packet.cycle_id + self._frame_every

    def _note_commands(self, rid: str, commands: list[CommandPacket]) -> None:
        if self.world.is_frozen(rid):
            return
        for c in commands:
            if c.sigma is not Sigma.SAFE:
                continue
            src = self.by_cycle.get((rid, c.cycle_id))
            if src is None or not src.tube:
                continue
            self.pending.append(PendingRollout(
                robot_id=rid, cycle_id=c.cycle_id, seq=c.seq, t_k=c.t_k, t_valid=c.T_valid, t_state=c.t_state,
                u=(c.u_safe.v, c.u_safe.omega), state=self.world.true_state(rid), state_time=self.world.now,
                # The gate records centre-point sets (obstacles inflated and the corridor
                # eroded by the robot's radius, paper eq. 4): the true body lies in set ⊕
                # footprint iff the true centre lies in the set, so the disc added is 0.
                radius=0.0,
                steps=tuple((s.t0, s.t1, (s.center[0], s.center[1]), tuple((g[0], g[1]) for g in s.generators))
                            for s in src.tube)))

    def sample(self, cycle: int, t: float) -> None:
        world = self.world
        for rid in self.robots:
            x, y, th = world.true_pose(rid)
            v, w = world.true_twist(rid)
            self.run.trajectories.setdefault(rid, []).append((t, x, y, th))
            decision = self.new_decisions.pop(rid, None)
            commands = self.new_commands.pop(rid, [])
            agent = self.agents[rid]
            self._note_commands(rid, commands)
            # The command the robot follows: the one in force, or the last one applied
            # while the stop manoeuvre after it (expiry, HOLD, STOP) runs to standstill;
            # its recorded tube covers both phases (DESIGN rule 8).
            following = agent.guard.following
            sound: dict[str, Any] = {"checked": False}
            if following is not None and following.sigma is Sigma.SAFE:
                src = self.by_cycle.get((rid, following.cycle_id))
                if src is not None and src.tube:
                    k = next((i for i, s in enumerate(src.tube) if s.t0 - 1e-9 <= t <= s.t1 + 1e-9), None)
                    if k is not None:
                        step = src.tube[k]
                        excess = point_in_zonotope((x, y), step.center, step.generators)
                        stopping = src.verified_until is not None and step.t0 >= src.verified_until - 1e-9
                        sound = {"checked": True, "inside": excess <= 1e-9, "excess_m": max(0.0, excess),
                                 "cycle_id": following.cycle_id, "step": k,
                                 "phase": "stop" if stopping else "execute"}
            clearance = world.clearance(rid)
            hazard = world.in_hazard(rid)
            est = self.packet.robots.get(rid) if self.packet is not None else None
            record = {
                "scenario": self.run.scenario.name, "cycle": cycle, "t": round(t, 6), "robot_id": rid,
                "true_pose": [x, y, th], "true_twist": [v, w],
                "estimated_pose": [est.pose.x, est.pose.y, est.pose.theta] if est is not None else None,
                "decision": decision.to_dict() if decision is not None else None,
                "commands": [c.to_dict() for c in commands],
                "applied": list(agent.applied), "applied_reason": agent.reason,
                "truth": {"clearance_m": clearance.min_m, "nearest": clearance.nearest,
                          "static_m": clearance.static_m, "people_m": _finite(clearance.people_m),
                          "robots_m": _finite(clearance.robots_m), "in_hazard": hazard,
                          "over_hazard": world.hazard_overlap(rid),
                          "on_floor": world.on_floor(rid), "goal_distance": world.goal_distance(rid)},
                "soundness": sound,
                "scene_cycle_id": self.scene.cycle_id if self.scene is not None else None,
            }
            self.run.records.append(record)
            if self.run.goal_reached.get(rid) is None and world.goal_distance(rid) <= 0.5:
                self.run.goal_reached[rid] = t
        self.run.people.append((round(t, 6), [(p.name, p.x, p.y, p.present) for p in world.pedestrians()]))
        for ev in world.events[self._seen_events:]:
            self.run.sim_events.append({"t": ev.t, "robot_id": ev.robot_id, "kind": ev.kind, "other": ev.other,
                                        "x": ev.x, "y": ev.y, "moving": ev.moving})
        self._seen_events = len(world.events)


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


async def run_scenario(
    scenario: Scenario,
    *,
    settings: Settings | None = None,
    cycles: int | None = None,
    keep_frames: int = 12,
    progress: Callable[[int, int], None] | None = None,
    shrink_tubes: float = 0.0,
    shrink_mates_by: float = 0.0,
) -> Run:
    """Run one scenario to completion in simulated time and return what was recorded.

    `shrink_tubes` (fault injection, in [0, 1)) shrinks every recorded step set about its
    centre by that fraction before the full-horizon soundness check; the gate is untouched.
    `shrink_mates_by` (fault injection, into the gate, in [0, 1)) makes the reach gate
    verify every robot against its mates' committed tubes shrunk by that fraction
    (shared.sim.committed.shrink_mates); the team-mate tube check should see it.
    """
    if not (0.0 <= shrink_tubes < 1.0):
        raise ValueError(f"shrink_tubes: expected a fraction in [0, 1), got {shrink_tubes!r}")
    if not (0.0 <= shrink_mates_by < 1.0):
        raise ValueError(f"shrink_mates: expected a fraction in [0, 1), got {shrink_mates_by!r}")
    settings = settings or sim_settings(scenario)
    n_cycles = cycles if cycles is not None else scenario.cycles
    clock = SimClock(0.0)
    broker = MemoryBroker(max_payload=settings.max_payload)
    world = World(scenario)
    world.trace_paths()
    robots = make_robots(world)
    run = Run(scenario=scenario, settings=settings, goal_reached={r: None for r in robots})
    ctxs: list[ServiceContext] = []
    radii = {rid: world.footprint_radius(rid) for rid in world.robot_ids}
    mates = CommittedTubeLog(radius=radii)
    bands = PeopleBandLog(dt=settings.reach.dt, radius=radii,
                          centre_space=reach_config(settings.reach).sets_in_centre_space)
    for name in SERVICES:
        service = build_service(name, settings, **AGENTS_START_WITH_SERVICES.get(name, {}))
        if isinstance(service, ReachService):
            # The evidence seam: the gate reports the tubes and sets it verifies against
            # (no change to what it decides).
            service.gate.observer = GateObservers((mates, bands))
            if shrink_mates_by > 0.0:
                shrink_mates(service.gate, shrink_mates_by)
        ctxs.append(await start_service(service, bus=broker.client(name, will=offline_will(name, "0")), clock=clock))
    agents: dict[str, RobotAgent] = {}
    receipts: dict[tuple[str, int], float] = {}
    robot_clocks: dict[str, OffsetClock] = {}
    for rid, robot in robots.items():
        agent = RobotAgent(rid, robot, settings.robots[rid])
        agent.guard = ReceiptGuard.around(agent.guard, receipts, clock.now)
        agents[rid] = agent
        bus = LinkBus(broker.client(f"agent-{rid}", will=agent_will(rid)), clock,
                      up=Link(scenario.network, scenario.seed, name=f"{rid}/up"),
                      down=Link(scenario.network, scenario.seed, name=f"{rid}/down"))
        # Each robot runs on its own clock (scenario offset and drift, DESIGN rule 9).
        spec = scenario.robot(rid)
        robot_clock = OffsetClock(clock, offset=spec.clock_offset_s, drift=spec.clock_drift_ppm * 1e-6)
        robot_clocks[rid] = robot_clock
        ctxs.append(await start_service(agent, bus=bus, clock=robot_clock, heartbeat=False))
    recorder = Recorder(run, world, robots, agents, keep_frames,
                        frame_every=max(1, n_cycles // max(1, keep_frames)))
    await recorder.attach(broker.client("recorder"))

    period = 1.0 / scenario.rate_hz
    # Sample just after each sync tick: the cycle's decisions are out by then (service
    # work takes no simulated time), while commands still travel the downlink.
    sample_offset = 1e-4
    try:
        for k in range(n_cycles):
            t_sample = k * period + sample_offset
            await _advance_until(clock, broker, world, t_sample)
            recorder.sample(k, clock.now())
            if progress is not None:
                progress(k + 1, n_cycles)
    finally:
        for ctx in reversed(ctxs):
            run.counters[f"{ctx.name}" + (f"-{ctx.instance}" if ctx.name == "agent" else "")] = dict(ctx.counters)
            await stop_service(ctx)
        await recorder.bus.close()
    full_horizon_soundness(run, world, recorder.pending, receipts,
                           watchdog_hz={rid: a.watchdog_hz for rid, a in agents.items()}, shrink=shrink_tubes,
                           robot_clocks=robot_clocks)
    by_robot: dict[str, list[tuple[int, float]]] = defaultdict(list)
    for (rid, seq), t in receipts.items():
        cyc = recorder.cmd_cycle.get((rid, seq))
        if cyc is not None:
            by_robot[rid].append((cyc, t))
    assert world.path_t is not None
    rows = [r.to_dict() for r in committed_soundness(mates, world.path_t, world.path_xy, by_robot, dt=world.dt)]
    run.committed_rows = rows
    run.committed = summarise_committed(rows, verifications=mates.verifications, mates_given=mates.mates_given,
                                        mates_not_given=mates.mates_not_given, shrink_mates=shrink_mates_by)
    run.people_bands = people_band_soundness(bands, world.path_t, world.path_people,
                                             {p.name: p.radius for p in scenario.pedestrians})
    return run


def watchdog_stop(p: PendingRollout, robot_clock: OffsetClock) -> float | None:
    """Simulated time at which the agent stops command `p`: its watchdog wakes at the
    exact expiry t_state + T_valid on the robot's clock (services/agent/service.py) and
    commands zero; the robot clock's sleep wakes 1 ns late on the base clock."""
    if p.t_state is None:
        return None
    return robot_clock.to_base(p.t_state + p.t_valid) + 1e-9


def full_horizon_soundness(run: Run, world: World, pending: list[PendingRollout],
                           receipts: dict[tuple[str, int], float], *, watchdog_hz: dict[str, float],
                           shrink: float = 0.0, robot_clocks: dict[str, OffsetClock] | None = None) -> None:
    """Roll out every SAFE command (shared.sim.soundness) and store the summary on `run`."""
    results = []
    for p in pending:
        index = world.robot_ids.index(p.robot_id)
        clock = (robot_clocks or {}).get(p.robot_id)
        stop_at = watchdog_stop(p, clock) if clock is not None else None
        res = rollout(p, world.params[p.robot_id], dt=world.dt, received_at=receipts.get((p.robot_id, p.seq)),
                      watchdog_hz=watchdog_hz[p.robot_id], seed=(run.scenario.seed, 7919, index, p.cycle_id, p.seq),
                      shrink=shrink, stop_at=stop_at)
        results.append(res)
    run.horizon = summarise(results, shrink=shrink)
    run.horizon_rows = [r.to_dict() for r in results]


async def _advance_until(clock: SimClock, broker: MemoryBroker, world: World, t_end: float) -> None:
    while True:
        await broker.settle()
        d = clock.next_deadline()
        if d is None or d > t_end:
            break
        world.step_to(d)
        clock.advance_to(d)
    world.step_to(t_end)
    clock.advance_to(t_end)
    await broker.settle()


# -- command line ----------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="reachgate sim",
                                description="Run paper scenarios against the real services in simulated time.")
    p.add_argument("--scenario", action="append", default=None,
                   help="S1|S2|S3|S4|all or a scenario YAML path (repeatable; default all)")
    p.add_argument("--out", required=True, help="output folder (report.json, cycles.jsonl, figures/)")
    p.add_argument("--seed", type=int, default=None, help="override every scenario's seed")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the paper's cycles)")
    p.add_argument("--vlm-latency", type=float, default=DEFAULT_VLM_LATENCY, help="simulated VLM latency (s)")
    p.add_argument("--llm-latency", type=float, default=DEFAULT_LLM_LATENCY, help="simulated LLM latency (s)")
    p.add_argument("--shrink-tubes", type=float, default=0.0, metavar="F",
                   help="FAULT INJECTION, for validating the soundness check only: shrink every recorded "
                        "tube step set by the fraction F in [0, 1) about its centre before the full-horizon "
                        "check (the gate is unchanged); the report then shows violations")
    p.add_argument("--shrink-mates", type=float, default=0.0, metavar="F",
                   help="FAULT INJECTION, for validating the team-mate tube check only: the reach gate "
                        "verifies every robot against its mates' committed tubes shrunk by the fraction F "
                        "in [0, 1) (this run's gate only); the report then shows committed_soundness "
                        "violations")
    p.add_argument("--odom-noise", type=float, default=None, metavar="SIGMA",
                   help="set every robot's odometry position noise σ_xy to SIGMA metres (the scenario's "
                        "`noise: odom_sigma_xy`; the σ the robots report changes with it)")
    p.add_argument("--reasoner", choices=("rules", "optimistic"), default="rules",
                   help="embedded reasoner: rules (default) or optimistic (always PROCEED, so every "
                        "refusal is the reach gate's)")
    p.add_argument("--stall-after", type=float, default=5.0, metavar="S",
                   help="report a robot as stalled (deadlock/livelock) when, not at its goal, it gains "
                        "no goal distance for longer than S seconds (default 5)")
    p.add_argument("--no-figures", action="store_true", help="skip figures (faster)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--verbose", action="store_true",
                   help="also show the services' log lines live on stderr (always in OUT/logs/sim.log)")
    return p


def scenario_names(values: list[str] | None) -> list[str]:
    if not values or values == ["all"]:
        return ["S1", "S2", "S3", "S4"]
    return [v for v in values]


def sim_main(argv: list[str]) -> int:
    p = _parser()
    args = p.parse_args(argv)
    if args.duration is not None and args.duration <= 0:
        p.error(f"--duration: expected a positive number of seconds, got {args.duration}")
    for name in ("vlm_latency", "llm_latency"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')}: expected a non-negative number of seconds")
    if not args.stall_after > 0:
        p.error(f"--stall-after: expected a positive number of seconds, got {args.stall_after}")
    if not (0.0 <= args.shrink_tubes < 1.0):
        p.error(f"--shrink-tubes: expected a fraction in [0, 1), got {args.shrink_tubes}")
    if not (0.0 <= args.shrink_mates < 1.0):
        p.error(f"--shrink-mates: expected a fraction in [0, 1), got {args.shrink_mates}")
    if args.odom_noise is not None and not (math.isfinite(args.odom_noise) and args.odom_noise >= 0.0):
        p.error(f"--odom-noise: expected a finite σ >= 0 in metres, got {args.odom_noise}")
    import structlog


    # The extras a run needs are checked before it, not found missing after it.
    for module in ("rich", *(() if args.no_figures else ("matplotlib",))):
        importlib.import_module(module)
    out = Path(args.out)
    scenarios = []
    for name in scenario_names(args.scenario):
        try:
            scenarios.append(load_scenario(name))
        except (ScenarioError, FileNotFoundError) as exc:
            p.error(f"--scenario: {exc}")
    # The services' log lines go to a file; the terminal gets the bar and the table.
    log_file = out / "logs" / "sim.log"
    configure_logging("info", file=log_file, console=args.verbose)
    runs = []
    try:
        for scenario in scenarios:
            if args.seed is not None:
                scenario = scenario.model_copy(update={"seed": args.seed})
            if args.odom_noise is not None:
                scenario = with_odom_noise(scenario, args.odom_noise)
            cycles = None if args.duration is None else max(1, int(round(args.duration * scenario.rate_hz)))
            settings = sim_settings(scenario, vlm_latency=args.vlm_latency, llm_latency=args.llm_latency,
                                    reasoner=args.reasoner)
            with structlog.contextvars.bound_contextvars(scenario=scenario.name):
                run = _run_with_progress(scenario, settings, cycles, quiet=args.quiet or args.verbose,
                                         shrink_tubes=args.shrink_tubes, shrink_mates_by=args.shrink_mates)
            run.stall_after_s = args.stall_after
            runs.append(run)
        write_outputs(runs, out, figures=not args.no_figures, list_files=False)
    except ModuleNotFoundError:
        raise  # a missing optional package: the CLI names the extra to install
    except Exception as exc:
        structlog.get_logger("reachgate.sim").exception("sim_failed")
        print(f"reachgate sim: failed: {type(exc).__name__}: {exc} (traceback in {log_file})", file=sys.stderr)
        return 1
    print_notices(run_notices(runs, json.loads((out / "report.json").read_text())["scenarios"]))
    return 0


def _run_with_progress(scenario: Scenario, settings: Settings, cycles: int | None, *, quiet: bool,
                       shrink_tubes: float = 0.0, shrink_mates_by: float = 0.0) -> Run:
    total = cycles if cycles is not None else scenario.cycles
    if quiet or not sys.stderr.isatty():
        print(f"reachgate sim: {scenario.name} ({total} cycles) …", file=sys.stderr, flush=True)
        return asyncio.run(run_scenario(scenario, settings=settings, cycles=cycles, shrink_tubes=shrink_tubes,
                                        shrink_mates_by=shrink_mates_by))
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn(f"{scenario.name}"), BarColumn(), MofNCompleteColumn(), TextColumn("cycles"),
                  TimeElapsedColumn(), transient=False) as bar:
        task = bar.add_task(scenario.name, total=total)
        return asyncio.run(run_scenario(scenario, settings=settings, cycles=cycles, shrink_tubes=shrink_tubes,
                                        shrink_mates_by=shrink_mates_by,
                                        progress=lambda k, n: bar.update(task, completed=k)))


def run_main(args: argparse.Namespace) -> int:
    """`reachgate run`: one scenario in one process, summary on stdout, no files."""

    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario = scenario.model_copy(update={"seed": args.seed})
    cycles = max(1, int(round(args.duration * scenario.rate_hz)))
    run = _run_with_progress(scenario, sim_settings(scenario), cycles, quiet=False)
    metrics = {scenario.name: scenario_metrics(run)}
    print(summary_table(metrics))

    print_notices(run_notices([run], metrics))
    return 0

