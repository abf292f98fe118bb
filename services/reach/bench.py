"""Benchmark of the reach SERVICE's work for one synced packet (`reachgate bench reach`).

`p50_ms`/`p99_ms` time `ReachService.on_packet` itself, the code gate 4 runs per synced
packet: the cycle's inputs (clock views, the ledger, each robot's compiled sets: per-robot
O⁺, dynamic obstacles re-inflated band by band every cycle), every robot's committed
tube and candidate tubes (computed once per cycle, batched where shapes agree), each
robot's predicates in turn against the others' committed tubes, its Decision with
certificate, the re-approval dwell and publishing it (JSON encoding included) on an
in-memory bus. Nothing is stubbed: the scene is the geometry gate's own `convert` output
for a synthetic camera frame (shared.geometry.bench), with R robots placed on free
floor, each given a PROCEED/AVOID_AND_PROCEED proposal and a recent SAFE command, so
η_int meets every other robot's tube; each robot reports having applied the command of
two cycles before (as its state echo does), so the ledger holds what it holds in service.

`kernel_p50_ms`/`kernel_p99_ms`: the engine calls of the same cycles on the same inputs
(committed tubes, candidate tubes, η_obs/η_cor/η_int per robot), without the service's
own work around them: what the engine costs inside the service figure, never instead of
it. The LP reference (shared.reach.bench) runs on those candidate tubes' step sets.

Two scenes: `static` (furniture only: compiled sets are cached per scene, as in the
service) and `dynamic` (a person among the detections: re-inflated every packet).
`new_scene` times what a new scene costs: compiling every robot's sets when it arrives
(`scene_compile`, `ReachService.on_scene`) plus the first packet on them. Wall-clock
via `time.perf_counter` (p50/p99) and this process's CPU time (`cpu_p50_ms`, steadier
on a shared machine), one thread, after warm-up.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import time
from typing import Any

import numpy as np

from contracts import (
    Action,
    GeometricScene,
    Pose,
    Proposal,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
)
from services.reach.decide import others_of, reach_config
from services.reach.service import ReachService
from services.settings import RobotConfig, Settings
from shared.bus.memory import MemoryBroker
from shared.geometry.bench import synthetic_scene
from shared.geometry.convert import GeometryRejection, convert
from shared.reach import evaluate_candidates
from shared.runtime import ServiceContext

__all__ = ["bench_main", "service_bench"]


class ReplayClock:
    """Wall-clock time that restarts at the same instant for every timed packet.

    Inside a packet `now()` advances with the real elapsed time (as the service's clock
    does in a deployment, so per-robot times differ), while every packet sees the same
    scene age: the scene never expires during a long run."""

    def __init__(self, start: float) -> None:
        self.start = start
        self._wall = time.perf_counter()

    def restart(self) -> None:
        self._wall = time.perf_counter()

    def now(self) -> float:
        return self.start + (time.perf_counter() - self._wall)

    def monotonic(self) -> float:
        return self.now()  # perf_counter never steps

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))

    async def sleep_until(self, t: float) -> None:
        await asyncio.sleep(max(0.0, t - self.now()))

    async def sleep_until_monotonic(self, t: float) -> None:
        await self.sleep_until(t)

#: Detections of the two scenes: the first 8 of the geometry bench's layout are
#: furniture; the 9th is a person (dynamic), 10 adds one more box.
STATIC_DETECTIONS = 8
DYNAMIC_DETECTIONS = 10
#: Cycles between a command's approval and the robot's echo that it applied it.
ECHO_LAG_CYCLES = 2
#: The cycle period of the synced packets (30 Hz).
PERIOD_S = 1.0 / 30.0


def _robot_ids(n: int) -> list[str]:
    return ["go2", "svea", *(f"robot{i}" for i in range(2, n))][:n]


def bench_scene(robots: int, dynamic: bool, *, seed: int = 7, detections: int | None = None) -> tuple[GeometricScene, dict[str, Pose], float]:
    """The geometry gate's scene for `robots` robots on free floor, and their poses."""
    interp, cal, specs, poses, map_prior, gsettings, now = synthetic_scene(
        detections if detections is not None else (DYNAMIC_DETECTIONS if dynamic else STATIC_DETECTIONS), seed=seed)
    rng = np.random.default_rng(seed)
    specs = dict(specs)
    poses = dict(poses)
    for rid in _robot_ids(robots)[2:]:
        specs[rid] = RobotConfig(footprint_radius=0.3, v_max=1.0)
    candidates = [(x, y) for x in np.arange(-1.0, 8.5, 0.9) for y in np.arange(-3.0, 3.1, 0.9)]
    order = rng.permutation(len(candidates))
    placed = [(p.x, p.y) for p in poses.values()]
    for rid in _robot_ids(robots)[2:]:
        for k in order:
            x, y = candidates[k]
            if all(np.hypot(x - a, y - b) > 0.9 for a, b in placed):
                poses[rid] = Pose(x=float(x), y=float(y), theta=float(rng.uniform(-np.pi, np.pi)),
                                  sigma_xy=0.03, sigma_theta=0.01)
                placed.append((x, y))
                break
    specs = {r: specs[r] for r in _robot_ids(robots)}
    # A robot placed inside an inflated obstacle has no corridor and the gate would hold
    # it without work: move such robots until the geometry gate accepts every one.
    for _ in range(50):
        try:
            scene = convert(interp, calibration=cal, robots=specs, poses={r: poses[r] for r in specs},
                            map_prior=map_prior, settings=gsettings, now=now, cycle_id=1)
        except GeometryRejection as exc:
            bad = getattr(exc, "robots", ()) or ()
            if not bad:
                raise
            for rid in bad:
                k = int(rng.integers(len(candidates)))
                x, y = candidates[k]
                poses[rid] = poses[rid].model_copy(update={"x": float(x), "y": float(y)})
            continue
        missing = [r for r, rc in scene.robots.items() if rc.corridor is None]
        if not missing:
            return scene, {r: poses[r] for r in specs}, now
        for rid in missing:
            x, y = candidates[int(rng.integers(len(candidates)))]
            poses[rid] = poses[rid].model_copy(update={"x": float(x), "y": float(y)})
    raise RuntimeError("bench: could not place the robots on free floor")


def _settings(scene: GeometricScene) -> Settings:
    robots = {}
    for rid in scene.robots:
        goal = (7.5, 0.0)
        if rid == "svea":
            robots[rid] = RobotConfig(platform="svea", footprint_radius=0.30, v_max=1.0, omega_max=1.0,
                                      v_cruise=0.4, goal=goal, max_curvature=1.5)
        else:
            robots[rid] = RobotConfig(platform="go2" if rid == "go2" else "generic", camera=rid == "go2",
                                      footprint_radius=0.35 if rid == "go2" else 0.3, v_max=0.8,
                                      omega_max=1.0, v_cruise=0.4, goal=goal)
    return Settings(robots=robots)


def _packet(poses: dict[str, Pose], now: float, cycle: int) -> SyncedPacket:
    states = {
        rid: SyncedRobotState(robot_id=rid, pose=p, v=0.3, omega=0.05, yaw_rate=0.05, mode="active",
                              streams=[StreamStamp(stream="odom", seq=cycle, stamp=now - 0.02)])
        for rid, p in poses.items()
    }
    return SyncedPacket(cycle_id=cycle, stamp=now - 0.02, robots=states, skew=0.0)


def _age_ledger(service: ReachService) -> None:
    """Every packet starts at the same clock instant (the scene stays fresh), so the cycle
    period that passes between packets is given to the ledger instead: its commands are
    one period older at each packet, as in the service."""
    ledger = service.gate.ledger
    ledger.entries = {rid: [dataclasses.replace(e, until=e.until - PERIOD_S) for e in es]
                      for rid, es in ledger.entries.items()}


async def _time_service(robots: int, dynamic: bool, repeats: int, warmup: int,
                        detections: int | None) -> dict[str, Any]:
    scene, poses, t_scene = bench_scene(robots, dynamic, detections=detections)
    settings = _settings(scene)
    # The bench's ledger is its own (`_age_ledger`): no earlier instance's commands.
    service = ReachService(settings, earlier_commands_s=0.0)
    now = t_scene + 0.05  # a fresh scene (observed 0.3 s before `t_scene`)
    clock = ReplayClock(now)
    bus = MemoryBroker(max_payload=settings.max_payload).client("reach-bench")
    await bus.start()
    service.ctx = ServiceContext(name="reach", instance="bench", bus=bus, clock=clock)
    gate = service.gate
    gate.scene = scene
    gate.proposal = Proposal(
        cycle_id=1, stamp=now - 0.1, backend="bench", action=Action.PROCEED,
        per_robot={rid: (Action.PROCEED if i % 2 == 0 else Action.AVOID_AND_PROCEED)
                   for i, rid in enumerate(scene.robots)})
    for rid in scene.robots:
        # Each robot has a recent approved command in the gate's ledger (η_int meets it)
        # and a clock the gate can place (telemetry stamped on a robot clock equal to it).
        gate.ledger.approve(rid, (0.3, 0.05), now + 0.5, 0)
        for k in range(20):
            gate.offsets[rid].telemetry(now - 0.02 - 0.05 * k, now - 0.05 * k)
            gate.offsets[rid].echo(now - 0.06 - 0.05 * k, now - 0.04 - 0.05 * k, now - 0.05 * k)
    warm, new_scene, scene_compile, cpu, kernel, kernel_cpu = [], [], [], [], [], []
    labels: dict[str, int] = {}
    rc = reach_config(service.cfg)
    tubes = []
    for i in range(warmup + repeats):
        _age_ledger(service)
        for rid in scene.robots:
            gate.ledger.applied(rid, i - ECHO_LAG_CYCLES)
        packet = _packet(poses, now, i)
        # The engine alone, on this cycle's inputs (prepared outside the timed region).
        clock.restart()
        cycle = gate.prepare_cycle(packet, clock.now())
        t0, c0 = time.perf_counter(), time.process_time()
        committed, planned = gate.plan_tubes(cycle)
        for rid, p in planned.items():
            service_sets = cycle.sets[rid]
            evaluate_candidates(p, service_sets.obstacles, service_sets.corridor, others_of(rid, committed), rc)
        kernel.append(time.perf_counter() - t0)
        kernel_cpu.append(time.process_time() - c0)
        if i == warmup:
            tubes = [p.tubes for p in planned.values()]
        clock.restart()
        t0, c0 = time.perf_counter(), time.process_time()
        await service.on_packet(packet, None)  # type: ignore[arg-type]
        warm.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        # A new scene, as the service takes it: its sets compiled on arrival
        # (`ReachService.on_scene`), then the next cycle on them; both timed.
        gate.forget_scene_sets()
        _age_ledger(service)
        clock.restart()
        t0 = time.perf_counter()
        gate.compile_scene_sets()
        t1 = time.perf_counter()
        await service.on_packet(packet, None)  # type: ignore[arg-type]
        new_scene.append(time.perf_counter() - t0)
        scene_compile.append(t1 - t0)
        gate.withheld.clear()  # keep every cycle an approving one, not a dwell
    for key, count in service.ctx.counters.items():
        if key.startswith("decisions."):
            labels[key.split(".", 1)[1]] = count
    await bus.close()
    w = np.asarray(warm[warmup:]) * 1e3
    n = np.asarray(new_scene[warmup:]) * 1e3
    c = np.asarray(cpu[warmup:]) * 1e3
    kern = np.asarray(kernel[warmup:]) * 1e3
    kc = np.asarray(kernel_cpu[warmup:]) * 1e3
    return {"p50_ms": float(np.percentile(w, 50)), "p99_ms": float(np.percentile(w, 99)),
            "cpu_p50_ms": float(np.percentile(c, 50)),
            "kernel_p50_ms": float(np.percentile(kern, 50)), "kernel_p99_ms": float(np.percentile(kern, 99)),
            "kernel_cpu_p50_ms": float(np.percentile(kc, 50)),
            "new_scene_p50_ms": float(np.percentile(n, 50)),
            "scene_compile_p50_ms": float(np.percentile(np.asarray(scene_compile[warmup:]) * 1e3, 50)),
            "obstacles": len(scene.obstacles),
            "dynamic_obstacles": sum(o.dynamic for o in scene.obstacles), "decisions": labels,
            "tubes": tubes}


def service_bench(robots: int, *, repeats: int = 100, warmup: int = 10, dynamic: bool = False,
                  detections: int | None = None) -> dict[str, Any]:
    """Time `ReachService.on_packet` for one realistic scene (see module docstring)."""
    return asyncio.run(_time_service(robots, dynamic, repeats, warmup, detections))


def bench_main(argv: list[str]) -> int:
    """``reachgate bench reach --robots R [--obstacles K] [--scene static|dynamic] [--repeats N] [--json]``."""
    parser = argparse.ArgumentParser(prog="reachgate bench reach",
                                     description="Time the reach service's work for one synced packet.")
    parser.add_argument("--robots", type=int, default=2, help="number of robots R (>= 1)")
    parser.add_argument("--obstacles", type=int, default=None,
                        help="detections in the camera frame the geometry gate converts (>= 1; default "
                             f"{STATIC_DETECTIONS} static, {DYNAMIC_DETECTIONS} dynamic)")
    parser.add_argument("--repeats", type=int, default=200, help="timed cycles (>= 1)")
    parser.add_argument("--scene", choices=["static", "dynamic"], default="static",
                        help="furniture only, or with a pedestrian (re-inflated every cycle)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.robots < 1:
        parser.error("argument --robots: expected an integer >= 1")
    if args.obstacles is not None and args.obstacles < 1:
        parser.error("argument --obstacles: expected an integer >= 1")
    if args.repeats < 1:
        parser.error("argument --repeats: expected an integer >= 1")
    # lazy-import: scipy (extra bench)
    from shared.reach.bench import lp_reference

    svc = service_bench(args.robots, repeats=args.repeats, dynamic=args.scene == "dynamic",
                        detections=args.obstacles)
    out = {"robots": args.robots, "scene": args.scene, "repeats": args.repeats,
           "p50_ms": round(svc["p50_ms"], 4), "p99_ms": round(svc["p99_ms"], 4),
           "cpu_p50_ms": round(svc["cpu_p50_ms"], 4), "new_scene_p50_ms": round(svc["new_scene_p50_ms"], 4),
           "scene_compile_p50_ms": round(svc["scene_compile_p50_ms"], 4),
           "kernel_p50_ms": round(svc["kernel_p50_ms"], 4), "kernel_p99_ms": round(svc["kernel_p99_ms"], 4),
           "kernel_cpu_p50_ms": round(svc["kernel_cpu_p50_ms"], 4),
           "obstacles": svc["obstacles"], "dynamic_obstacles": svc["dynamic_obstacles"],
           "decisions": svc["decisions"]}
    out |= lp_reference(svc["tubes"])
    if args.json:
        print(json.dumps(out))
        return 0
    rows = [("robots", out["robots"]), ("scene", f"{out['scene']} ({out['obstacles']} obstacles)"),
            ("repeats", out["repeats"]), ("service p50 [ms]", f"{out['p50_ms']:.3f}"),
            ("service p99 [ms]", f"{out['p99_ms']:.3f}"), ("service CPU p50 [ms]", f"{out['cpu_p50_ms']:.3f}"),
            ("new scene p50 [ms]", f"{out['new_scene_p50_ms']:.3f}"),
            ("  of which on arrival", f"{out['scene_compile_p50_ms']:.3f}"),
            ("kernel p50 [ms]", f"{out['kernel_p50_ms']:.3f}"), ("kernel p99 [ms]", f"{out['kernel_p99_ms']:.3f}"),
            ("kernel CPU p50 [ms]", f"{out['kernel_cpu_p50_ms']:.3f}"),
            ("LP test [us]", f"{out['lp_us_per_test']:.2f}"), ("engine test [us]", f"{out['engine_us_per_test']:.4f}"),
            ("lp_reference_ratio", f"{out['lp_reference_ratio']:.1f}"), ("LP agreement", f"{out['lp_agreement']:.3f}")]
    for name, value in rows:
        print(f"{name:<22}{value}")
    return 0
