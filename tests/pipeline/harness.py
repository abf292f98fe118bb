"""A whole reachgate stack for behaviour tests, on the in-memory bus or real Mosquitto.

The same services and agents as a deployment: every service has its own bus client (an
aiomqtt `MqttBus` on Mosquitto, or a `MemoryBus` client), the agents use the robot-side
paho transport on Mosquitto, and robots are `KinematicRobot`s. A monitor client records
every command packet, decision and failure event so tests assert what a robot would see.
"""

from __future__ import annotations

import asyncio
import itertools
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from contracts import CommandPacket, Decision, FailureEvent, Polygon, Sigma
from contracts import topics as T
from services.agent.service import RobotAgent, agent_will
from services.agent.transport import PahoBus
from services.scene.backends.scripted import ScriptedSceneBackend
from services.settings import RobotConfig, Settings
from shared.bus import Bus, Message
from shared.bus.memory import MemoryBroker
from shared.bus.mqtt import MqttBus
from shared.clock import Clock, SystemClock
from shared.geometry.convert import MapPrior
from shared.runtime import ServiceContext, offline_will, start_service, stop_service
from shared.stack import SERVICES, build_service
from tests.fakes.robots import KinematicRobot

_ids = itertools.count()

CLEAR_SCENE: dict[str, Any] = {"objects": [], "floor": [], "hazards": [], "goal": None, "summary": "clear"}

START = {"go2": (0.0, 1.0, 0.0), "svea": (0.0, -1.2, 0.0)}


# The site rule for people (`known_free_clears_people`, README "World model"): these tests
# are about the pipeline, and under the default sound rule one camera leaves no robot a way.
SITE_RULE = {"world_model": {"known_free_clears_people": True}}


def lab_settings(**overrides: Any) -> Settings:
    """A 12 m x 6 m room with goals 8 m ahead of both robots."""
    workspace = Polygon(exterior=[(-2.0, -3.0), (10.0, -3.0), (10.0, 3.0), (-2.0, 3.0)])
    robots = {
        "go2": RobotConfig(platform="go2", camera=True, footprint_radius=0.35, v_cruise=0.4, goal=(8.0, 1.0)),
        "svea": RobotConfig(platform="svea", footprint_radius=0.32, v_cruise=0.4, goal=(8.0, -1.2)),
    }
    data: dict[str, Any] = {"robots": robots,
                            "geometry": {"map": MapPrior(workspace=workspace, goal=(8.0, 0.0)),
                                         "conversion": SITE_RULE}}
    data.update(overrides)
    return Settings(**data)


class OffsetClock:
    """A robot whose clock is off by `offset` seconds (skew or a stale publisher)."""

    def __init__(self, base: Clock, offset: float) -> None:
        self.base = base
        self.offset = offset

    def now(self) -> float:
        return self.base.now() + self.offset

    def monotonic(self) -> float:
        return self.base.monotonic()

    async def sleep(self, seconds: float) -> None:
        await self.base.sleep(seconds)

    async def sleep_until(self, t: float) -> None:
        await self.base.sleep_until(t - self.offset)

    async def sleep_until_monotonic(self, t: float) -> None:
        await self.base.sleep_until_monotonic(t)


class Stack:
    def __init__(self, settings: Settings, *, bus_kind: str, broker_url: str | None = None,
                 scene_outputs: list[Any] | None = None, clock_offsets: dict[str, float] | None = None,
                 starts: dict[str, tuple[float, float, float]] | None = None) -> None:
        self.settings = settings
        self.bus_kind = bus_kind
        self.broker_url = broker_url
        self.clock = SystemClock()
        self.memory = MemoryBroker() if bus_kind == "memory" else None
        self.scene_backend = ScriptedSceneBackend(scene_outputs or [CLEAR_SCENE])
        self.offsets = clock_offsets or {}
        self.starts = {**START, **(starts or {})}
        self.tag = f"t{next(_ids)}"
        self.ctxs: list[ServiceContext] = []
        self.robots: dict[str, KinematicRobot] = {}
        self.agents: dict[str, RobotAgent] = {}
        self.commands: dict[str, list[CommandPacket]] = defaultdict(list)
        self.decisions: dict[str, list[Decision]] = defaultdict(list)
        self.events: list[FailureEvent] = []

    def bus(self, name: str, *, agent: bool = False, will: Any = None) -> Bus:
        if self.memory is not None:
            return self.memory.client(name, will=will)
        assert self.broker_url is not None
        cid = f"{self.tag}-{name}"
        if agent:
            return PahoBus(url=self.broker_url, client_id=cid, will=will)
        return MqttBus(url=self.broker_url, client_id=cid, will=will, backoff_max=0.5)

    async def start(self, *, services: tuple[str, ...] = SERVICES, agents: bool = True) -> None:
        monitor = self.bus("monitor")
        await monitor.start()
        await monitor.subscribe(T.ALL_COMMANDS, self._record_command)
        await monitor.subscribe(T.ALL_DECISIONS, self._record_decision)
        await monitor.subscribe(T.ALL_EVENTS, self._record_event)
        self.monitor = monitor
        for name in services:
            kwargs = {"backend": self.scene_backend} if name == "scene" else {}
            service = build_service(name, self.settings, **kwargs)
            self.ctxs.append(await start_service(service, bus=self.bus(name, will=offline_will(name, "0")),
                                                 clock=self.clock))
        if agents:
            for rid, cfg in self.settings.robots.items():
                clock: Clock = OffsetClock(self.clock, self.offsets[rid]) if rid in self.offsets else self.clock
                robot = KinematicRobot(clock, self.starts[rid], platform=cfg.platform, camera=cfg.camera)
                agent = RobotAgent(rid, robot, cfg, keep_log=True)
                self.robots[rid], self.agents[rid] = robot, agent
                self.ctxs.append(await start_service(agent, bus=self.bus(f"agent-{rid}", agent=True,
                                                                         will=agent_will(rid)),
                                                     clock=clock, heartbeat=False))
        if self.memory is None:
            await self.wait_for(lambda: all(c.bus.connected for c in self.ctxs) and monitor.connected, 10.0,
                                "every client connected")

    async def stop(self) -> None:
        try:
            await asyncio.wait_for(asyncio.gather(*(stop_service(ctx) for ctx in reversed(self.ctxs))), 15.0)
        except TimeoutError:
            for t in asyncio.all_tasks():
                print("TASK", t.get_name(), file=sys.stderr)
                t.print_stack(file=sys.stderr)
            raise
        await self.monitor.close()

    async def _record_command(self, msg: Message) -> None:
        pkt = CommandPacket.from_bytes(msg.payload)
        self.commands[pkt.robot_id].append(pkt)

    async def _record_decision(self, msg: Message) -> None:
        d = Decision.from_bytes(msg.payload)
        self.decisions[d.robot_id].append(d)

    async def _record_event(self, msg: Message) -> None:
        self.events.append(FailureEvent.from_bytes(msg.payload))

    async def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout}s waiting for: {what}")
            await asyncio.sleep(0.02)

    def safe_commands(self, robot_id: str) -> list[CommandPacket]:
        return [c for c in self.commands[robot_id] if c.sigma is Sigma.SAFE]

    def moved(self, robot_id: str) -> bool:
        return any(v != 0.0 or w != 0.0 for _, v, w in self.robots[robot_id].history)
