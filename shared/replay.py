"""`reachgate replay BAG --map TOPICS.yaml`: recorded robots through the real gates.

The same services and `RobotAgent`s as `reachgate sim`, over the in-memory bus in
simulated time, but the robots are `BagRobot`s: the recorded odometry, IMU and images of
a rosbag2, converted exactly as the live ROS 2 adapter converts them, enter through the
agents' seam at their recorded times. Output: the report and cycle log of `reachgate
sim` (report.json, cycles.jsonl, scenes.jsonl, events.jsonl) plus commands.jsonl, the
cmd_vel each agent would have sent.

There is no ground truth in a recording: collisions, true clearances, tube soundness and
goal arrival are not measured, and the report says so (`ground_truth: false`, those
metrics null, a line under the table) rather than printing zeros.

TOPICS.yaml: `robots: {ROBOT_ID: <the ros2 adapter block of the team file>}`; robots
not in the map are left out of the replayed team.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path
from typing import Any

import orjson
import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from contracts import CommandPacket, Decision, FailureEvent, GeometricScene, SyncedPacket
from contracts import topics as T
from services.agent.ros2.convert import conversion
from services.agent.ros2.settings import Ros2Map
from services.agent.service import RobotAgent, agent_will
from services.settings import Settings, load_settings
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import ServiceContext, offline_will, start_service, stop_service
from shared.sim.report import NOTES, scenario_metrics, summary_table, to_json_safe
from shared.sim.run import Run
from shared.sim.scenario import Scenario
from shared.stack import AGENTS_START_WITH_SERVICES, SERVICES, build_service

#: Report metrics that need ground truth; null in a replay.
GROUND_TRUTH_METRICS = ("collisions", "collision_events", "min_clearance_m", "min_inter_robot_m",
                        "min_pedestrian_clearance_m", "soundness_checked", "soundness_violations",
                        "soundness_max_excess_m", "goal_reached", "goal_time_s", "moving_cycles_in_hazard",
                        "approved_toward_hazard", "approved_toward_hazard_cycles", "motion")
NO_GROUND_TRUTH = ("no ground truth: a replay of recorded data; collisions, clearances, tube soundness, goal "
                   "arrival and hazard entries are not measured (null), decisions and commands are.")


class TopicMap(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    robots: dict[str, Ros2Map]


def load_topic_map(path: str | Path) -> TopicMap:
    path = Path(path)
    try:
        return TopicMap.model_validate(yaml.safe_load(path.read_text()) or {})
    except OSError as exc:
        raise ValueError(f"--map: cannot read {path}: {exc.strerror}") from exc
    except (yaml.YAMLError, ValidationError) as exc:
        raise ValueError(f"--map: {path}: {exc}") from exc


class _Sampler:
    """Per cycle and robot: decision, commands, what the agent applied (no truth)."""

    def __init__(self, agents: dict[str, RobotAgent]) -> None:
        self.agents = agents
        self.records: list[dict[str, Any]] = []
        self.scenes: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.packet: SyncedPacket | None = None
        self.scene_cycle: int | None = None
        self.new_decisions: dict[str, Decision] = {}
        self.new_commands: dict[str, list[CommandPacket]] = {r: [] for r in agents}

    async def attach(self, bus: Any) -> None:
        await bus.start()
        await bus.subscribe(T.ALL_DECISIONS, self._decision)
        await bus.subscribe(T.ALL_COMMANDS, self._command)
        await bus.subscribe(T.GEOMETRY, self._scene)
        await bus.subscribe(T.ALL_EVENTS, self._event)
        await bus.subscribe(T.SYNCED, self._packet)
        self.bus = bus

    async def _decision(self, msg: Message) -> None:
        d = Decision.from_bytes(msg.payload)
        self.new_decisions[d.robot_id] = d

    async def _command(self, msg: Message) -> None:
        c = CommandPacket.from_bytes(msg.payload)
        self.new_commands.setdefault(c.robot_id, []).append(c)

    async def _scene(self, msg: Message) -> None:
        s = GeometricScene.from_bytes(msg.payload)
        self.scene_cycle = s.cycle_id
        self.scenes.append(s.to_dict())

    async def _event(self, msg: Message) -> None:
        self.events.append(FailureEvent.from_bytes(msg.payload).to_dict())

    async def _packet(self, msg: Message) -> None:
        self.packet = SyncedPacket.from_bytes(msg.payload)

    def sample(self, name: str, cycle: int, t: float) -> None:
        for rid, agent in self.agents.items():
            decision = self.new_decisions.pop(rid, None)
            commands = self.new_commands.get(rid, [])
            self.new_commands[rid] = []
            est = self.packet.robots.get(rid) if self.packet is not None else None
            self.records.append({
                "scenario": name, "cycle": cycle, "t": round(t, 6), "robot_id": rid,
                "true_pose": None, "true_twist": None,
                "estimated_pose": [est.pose.x, est.pose.y, est.pose.theta] if est is not None else None,
                "decision": decision.to_dict() if decision is not None else None,
                "commands": [c.to_dict() for c in commands],
                "applied": list(agent.applied), "applied_reason": agent.reason,
                "truth": None, "soundness": {"checked": False, "reason": "no_ground_truth"},
                "scene_cycle_id": self.scene_cycle,
            })


async def replay_bag(bag: str | Path, topic_map: TopicMap, settings: Settings, *,
                     duration: float | None = None) -> dict[str, Any]:
    """Replay `bag` through the gates; returns {"records", "scenes", "events", "commands",
    "refused", "counters", "cycles", "t0"}. Raises BagError / ValueError naming the problem."""
    # lazy-import: rosbags (extra ros2)
    from services.agent.ros2.bag import BagRobot, read_bag

    unknown = [r for r in topic_map.robots if r not in settings.robots]
    if unknown:
        raise ValueError(f"--map: robots {unknown} are not in the settings' robots ({', '.join(settings.robots)})")
    settings = settings.model_copy(update={"robots": {r: settings.robots[r] for r in topic_map.robots}})
    convs = {rid: conversion(m, sigma_xy=settings.robots[rid].localisation.sigma_xy,
                             sigma_theta=settings.robots[rid].localisation.sigma_theta,
                             camera_id=settings.geometry.camera.camera_id)
             for rid, m in topic_map.robots.items()}
    recordings = read_bag(bag, dict(topic_map.robots), convs)
    t0 = min(min(ts[0] for ts in rec.times.values()) for rec in recordings.values())
    t1 = max(max(ts[-1] for ts in rec.times.values()) for rec in recordings.values())
    clock = SimClock(t0)
    broker = MemoryBroker(max_payload=settings.max_payload)
    ctxs: list[ServiceContext] = []
    for name in SERVICES:
        ctxs.append(await start_service(build_service(name, settings, **AGENTS_START_WITH_SERVICES.get(name, {})),
                                        bus=broker.client(name, will=offline_will(name, "0")), clock=clock))
    robots = {rid: BagRobot(rec, clock, platform=settings.robots[rid].platform) for rid, rec in recordings.items()}
    agents: dict[str, RobotAgent] = {}
    for rid, robot in robots.items():
        agents[rid] = RobotAgent(rid, robot, settings.robots[rid])
        ctxs.append(await start_service(agents[rid], bus=broker.client(f"agent-{rid}", will=agent_will(rid)),
                                        clock=clock, heartbeat=False))
    sampler = _Sampler(agents)
    await sampler.attach(broker.client("recorder"))
    period = 1.0 / settings.sync.rate_hz
    span = t1 - t0 if duration is None else min(duration, t1 - t0)
    n_cycles = max(1, int(span / period))
    counters: dict[str, dict[str, int]] = {}
    name = Path(bag).name
    try:
        for k in range(n_cycles):
            t_sample = t0 + k * period + 1e-4
            while True:
                await broker.settle()
                d = clock.next_deadline()
                if d is None or d > t_sample:
                    break
                clock.advance_to(d)
            clock.advance_to(t_sample)
            await broker.settle()
            sampler.sample(name, k, clock.now() - t0)
    finally:
        for ctx in reversed(ctxs):
            counters[ctx.name + (f"-{ctx.instance}" if ctx.name == "agent" else "")] = dict(ctx.counters)
            await stop_service(ctx)
        await sampler.bus.close()
    return {"name": name, "records": sampler.records, "scenes": sampler.scenes, "events": sampler.events,
            "commands": {rid: [(t - t0, v, w) for t, v, w in r.applied] for rid, r in robots.items()},
            "refused": {rid: dict(rec.refused) for rid, rec in recordings.items()},
            "counters": counters, "cycles": n_cycles, "t0": t0, "settings": settings}


def write_replay(result: dict[str, Any], out: Path) -> dict[str, Any]:
    """report.json / cycles.jsonl / scenes.jsonl / events.jsonl / commands.jsonl, and the
    summary table of `reachgate sim` with the ground-truth columns marked unmeasured."""

    settings: Settings = result["settings"]
    # The report reads a scenario's name, rate and hazards only; a recording has no
    # scenario file, so the record is built without one (no floor, no robots to validate).
    scenario = Scenario.model_construct(name=result["name"], cycles=result["cycles"], rate_hz=settings.sync.rate_hz,
                                        hazards=[], robots=[], floor=[])
    run = Run(scenario=scenario, settings=settings, records=result["records"], scenes=result["scenes"],
              events=result["events"])
    metrics = scenario_metrics(run)
    for key in GROUND_TRUTH_METRICS:
        metrics[key] = None
    metrics["ground_truth"] = False
    metrics["refused_messages"] = result["refused"]
    metrics["commands_out"] = {rid: sum(1 for _, v, w in cmds if (v, w) != (0.0, 0.0))
                               for rid, cmds in result["commands"].items()}
    report = {"scenarios": {result["name"]: metrics}, "notes": {**NOTES, "ground_truth": NO_GROUND_TRUTH}}
    out.mkdir(parents=True, exist_ok=True)

    def dump(x: Any, indent: bool = False) -> bytes:
        return orjson.dumps(to_json_safe(x), option=orjson.OPT_INDENT_2 if indent else 0)

    paths = {k: out / f"{k}.jsonl" for k in ("cycles", "scenes", "events", "commands")}
    (out / "report.json").write_bytes(dump(report, indent=True))
    rows = {"cycles": result["records"], "scenes": [{"scenario": result["name"], **s} for s in result["scenes"]],
            "events": [{"scenario": result["name"], "type": "failure", **e} for e in result["events"]],
            "commands": [{"robot_id": rid, "t": t, "v": v, "omega": w}
                         for rid, cmds in result["commands"].items() for t, v, w in cmds]}
    for key, path in paths.items():
        path.write_bytes(b"".join(dump(r) + b"\n" for r in rows[key]))
    print(summary_table({result["name"]: metrics}), end="")
    print(f"{NO_GROUND_TRUTH}\ncommands out (non-zero cmd_vel changes): {metrics['commands_out']}; "
          f"refused messages: {result['refused']}")
    print(f"report:  {out / 'report.json'}\nlogs:    {', '.join(str(p) for p in paths.values())}")
    return report


def replay_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate replay",
                                description="Replay a rosbag2 (MCAP or sqlite3) through the gates in simulated time.")
    p.add_argument("bag", help="rosbag2 folder (or .mcap / .db3 file)")
    p.add_argument("--map", required=True, help="TOPICS.yaml: robots: {ID: <ros2 adapter block>}")
    p.add_argument("--config", help="settings YAML (team_file, map, gates); else REACHGATE_CONFIG / defaults")
    p.add_argument("--out", default="runs/replay", help="output folder (default runs/replay)")
    p.add_argument("--duration", type=float, default=None, help="replay at most this many seconds")
    args = p.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        p.error(f"--duration: expected a positive number of seconds, got {args.duration}")
    # lazy-import: rosbags (extra ros2)
    from services.agent.ros2.bag import BagError

    try:
        topic_map = load_topic_map(args.map)
        settings = load_settings(args.config)
        result = asyncio.run(replay_bag(args.bag, topic_map, settings, duration=args.duration))
    except ImportError as exc:
        print(f"reachgate replay: needs the ros2 extra (pip install 'reachgate[ros2]'): {exc}", file=sys.stderr)
        return 2
    except (BagError, ValueError, FileNotFoundError) as exc:
        print(f"reachgate replay: {exc}", file=sys.stderr)
        return 2
    write_replay(result, Path(args.out))
    return 0
