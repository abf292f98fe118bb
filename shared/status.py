"""`reachgate status` and the live view of `reachgate up`: what the stack is doing now.

Read from the bus only, like any other client (it works for a stack started elsewhere,
e.g. by compose): health heartbeats (`reachgate/health/+`, retained), decisions
(`reachgate/pipeline/decision/+`), commands (`reachgate/robots/+/cmd`), agent status
(`reachgate/robots/+/status`), failure events and the broker's `$SYS` topics. It never
publishes and has no authority; it only reports.

`StackStatus` is the state (pure, fed with messages and receipt times); `StatusMonitor`
subscribes a bus to it; `render` draws a snapshot with rich (the `sim` extra), and a
snapshot is plain JSON for `--json`. Ages are measured on this machine's clock from
receipt, so they hold across machines whose clocks disagree. Unknown is shown as
unknown: a heartbeat older than `stale_after_s` reads `stale`, never `ok`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from contracts import AgentStatus, CommandPacket, Decision, FailureEvent, Health, Sigma
from contracts import topics as T
from shared.bus import Bus, Message
from shared.bus.mqtt import MqttBus
from shared.limits import at_most

#: Every heartbeat, per service and per instance (`health/<service>[/<instance>]`).
HEALTH_TOPICS = f"{T.PREFIX}/health/#"

#: Mosquitto's `$SYS` topics worth showing (published every `sys_interval`, default 10 s).
BROKER_TOPICS = {
    "$SYS/broker/version": "version",
    "$SYS/broker/uptime": "uptime",
    "$SYS/broker/clients/connected": "clients_connected",
    "$SYS/broker/messages/received": "messages_received",
    "$SYS/broker/messages/sent": "messages_sent",
}


@dataclass
class RobotView:
    decision: Decision | None = None
    decision_at: float | None = None
    decision_times: deque[float] = field(default_factory=lambda: deque(maxlen=1000))
    command: CommandPacket | None = None
    command_at: float | None = None
    agent: AgentStatus | None = None
    agent_at: float | None = None


@dataclass
class ServiceView:
    health: Health
    at: float


class StackStatus:
    """Everything the view shows, updated message by message (thread-safe)."""

    def __init__(self, *, broker_url: str, rate_window_s: float = 5.0, stale_after_s: float = 3.0,
                 robots: tuple[str, ...] = (), services: tuple[str, ...] = ()) -> None:
        self.broker_url = broker_url
        #: Expected robots and services: shown even before (or without) a message, as unseen.
        self.expected_services = services
        self.rate_window_s = rate_window_s
        self.stale_after_s = stale_after_s
        self.connected = False
        self.connected_since: float | None = None
        self.broker: dict[str, str] = {}
        self.robots: dict[str, RobotView] = {}
        self.services: dict[tuple[str, str], ServiceView] = {}
        self.failures: Counter[str] = Counter()
        self.invalid: Counter[str] = Counter()
        self._lock = threading.Lock()
        for rid in robots:
            self._robot(rid)

    # -- inputs ------------------------------------------------------------------------

    def on_connection(self, connected: bool, now: float) -> None:
        with self._lock:
            if connected and not self.connected:
                self.connected_since = now
            self.connected = connected

    def on_message(self, msg: Message, now: float) -> None:
        """Route one bus message by topic; an invalid payload is counted, never shown as data."""
        topic = msg.topic
        try:
            with self._lock:
                if topic.startswith("$SYS/"):
                    if topic in BROKER_TOPICS:
                        self.broker[BROKER_TOPICS[topic]] = msg.payload.decode("utf-8", "replace")[:80]
                elif T.matches(HEALTH_TOPICS, topic):
                    h = Health.from_bytes(msg.payload)
                    self.services[(h.service, h.instance)] = ServiceView(h, now)
                elif T.matches(T.ALL_DECISIONS, topic):
                    d = Decision.from_bytes(msg.payload)
                    r = self._robot(d.robot_id)
                    r.decision, r.decision_at = d, now
                    r.decision_times.append(now)
                elif T.matches(T.ALL_COMMANDS, topic):
                    c = CommandPacket.from_bytes(msg.payload)
                    r = self._robot(c.robot_id)
                    r.command, r.command_at = c, now
                elif T.matches(T.ALL_AGENT_STATUS, topic):
                    a = AgentStatus.from_bytes(msg.payload)
                    r = self._robot(a.robot_id)
                    r.agent, r.agent_at = a, now
                elif T.matches(T.ALL_EVENTS, topic):
                    e = FailureEvent.from_bytes(msg.payload)
                    self.failures[f"{e.stage}:{e.reason}"] += 1
        except (ValidationError, ValueError):
            with self._lock:
                self.invalid[T.kind_of(topic) if topic.startswith(T.PREFIX) else topic] += 1

    def _robot(self, robot_id: str) -> RobotView:
        return self.robots.setdefault(robot_id, RobotView())

    # -- output ------------------------------------------------------------------------

    def snapshot(self, now: float) -> dict[str, Any]:
        """Plain data (JSON-able) of what the view shows at `now`."""
        with self._lock:
            robots = {rid: self._robot_snapshot(r, now) for rid, r in sorted(self.robots.items())}
            services = {}
            # One instance of a service shows under the service's name; several (scene
            # workers, each with its own <host>-<pid> instance) as name[instance].
            per_name: dict[str, int] = {}
            for name, _ in self.services:
                per_name[name] = per_name.get(name, 0) + 1
            for (name, instance), sv in sorted(self.services.items()):
                age = now - sv.at
                status: str = sv.health.status
                if status == "ok" and not at_most(age, self.stale_after_s):
                    status = "stale"
                key = name if per_name[name] == 1 else f"{name}[{instance}]"
                services[key] = {"status": status, "heartbeat_age_s": round(age, 2),
                                 "counters": dict(sorted(sv.health.counters.items()))}
            for name in self.expected_services:
                if not any(n == name for n, _ in self.services):
                    services[name] = {"status": "unseen", "heartbeat_age_s": None, "counters": {}}
            return {
                "broker": {"url": self.broker_url, "connected": self.connected,
                           "connected_for_s": round(now - self.connected_since, 1)
                           if self.connected and self.connected_since is not None else None,
                           **self.broker},
                "robots": robots,
                "services": services,
                "failures": dict(self.failures.most_common()),
                "invalid_messages": dict(self.invalid),
            }

    def _robot_snapshot(self, r: RobotView, now: float) -> dict[str, Any]:
        recent = [t for t in r.decision_times if now - t <= self.rate_window_s]
        # Over the window, or over the time since the first decision seen if shorter.
        span = min(self.rate_window_s, now - r.decision_times[0]) if r.decision_times else self.rate_window_s
        out: dict[str, Any] = {"decisions_per_s": round(len(recent) / max(span, 0.5), 1)}
        if r.decision is not None and r.decision_at is not None:
            d = r.decision
            out["decision"] = {"label": d.label.value, "sigma": d.sigma.value, "reason": d.reason,
                               "cycle_id": d.cycle_id, "age_s": round(now - r.decision_at, 2),
                               "v": d.u_safe.v, "omega": d.u_safe.omega}
        if r.command is not None and r.command_at is not None:
            c = r.command
            age = now - r.command_at
            out["command"] = {"label": c.d.value, "sigma": c.sigma.value, "reason": c.reason, "seq": c.seq,
                              "v": c.u_safe.v, "omega": c.u_safe.omega, "T_valid": c.T_valid,
                              "age_s": round(age, 2),
                              # As seen from here: SAFE and received less than T_valid ago. The
                              # robot decides on its own clock (eq. 15); "agent" says what it applies.
                              "in_force": c.sigma is Sigma.SAFE and at_most(age, c.T_valid)}
        if r.agent is not None and r.agent_at is not None:
            a = r.agent
            out["agent"] = {"online": a.online, "applying": a.applying, "reason": a.reason,
                            "last_cmd_seq": a.last_cmd_seq, "age_s": round(now - r.agent_at, 2)}
        return out


class StatusMonitor:
    """Subscribes `bus` to a `StackStatus` (no publishing)."""

    def __init__(self, bus: Bus, status: StackStatus, clock: Callable[[], float] = time.monotonic) -> None:
        self.bus = bus
        self.status = status
        self.clock = clock

    async def start(self) -> None:
        await self.bus.start()
        for topic_filter in (HEALTH_TOPICS, T.ALL_DECISIONS, T.ALL_COMMANDS, T.ALL_AGENT_STATUS, T.ALL_EVENTS,
                             "$SYS/broker/version", "$SYS/broker/uptime", "$SYS/broker/clients/connected",
                             "$SYS/broker/messages/received", "$SYS/broker/messages/sent"):
            await self.bus.subscribe(topic_filter, self._on_message)

    async def _on_message(self, msg: Message) -> None:
        self.status.on_message(msg, self.clock())

    def poll_connection(self) -> None:
        self.status.on_connection(self.bus.connected, self.clock())

    async def run(self, until: Callable[[], bool], period: float = 0.1) -> None:
        while not until():
            self.poll_connection()
            await asyncio.sleep(period)
        self.poll_connection()


# -- rendering (rich: the `sim` extra) -------------------------------------------------


def _age(s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return "–"
    return f"{s:.1f} s" if s < 120 else f"{s / 60:.0f} min"


def _counters(c: dict[str, int], top: int = 4) -> str:
    published = sum(v for k, v in c.items() if k.startswith("published."))
    rest = sorted(((k, v) for k, v in c.items() if not k.startswith("published.")), key=lambda kv: -kv[1])
    parts = [f"published {published}"] + [f"{k} {v}" for k, v in rest[:top]]
    if len(rest) > top:
        parts.append(f"+{len(rest) - top} more")
    return ", ".join(parts)


def render(snap: dict[str, Any], processes: list[tuple[str, int, str]] | None = None) -> Any:
    """A rich renderable of `snap` (and of `up`'s child processes: name, pid, state)."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    b = snap["broker"]
    state = f"connected for {_age(b['connected_for_s'])}" if b["connected"] else "NOT CONNECTED"
    extra = ", ".join(f"{k.replace('_', ' ')} {b[k]}" for k in ("version", "clients_connected", "uptime") if k in b)
    header = Text.assemble(("broker ", "bold"), f"{b['url']}: ", (state, "green" if b["connected"] else "bold red"),
                           f" ({extra})" if extra else "")

    robots = Table(title="robots", title_justify="left", expand=False)
    for col in ("robot", "decision", "reason", "dec/s", "command in force", "cmd age", "agent applies"):
        robots.add_column(col, no_wrap=col != "reason")
    for rid, r in snap["robots"].items():
        d, c, a = r.get("decision"), r.get("command"), r.get("agent")
        label = f"{d['label']} ({_age(d['age_s'])} ago)" if d else "none seen"
        if c is None:
            cmd = "none yet"
        elif c["in_force"]:
            cmd = f"{c['label']} v={c['v']:.2f} ω={c['omega']:.2f}"
        elif c["sigma"] == "SAFE":
            cmd = f"none ({c['label']} expired)"
        else:
            cmd = f"zero velocity ({c['label']})"
        applies = "–" if a is None else ("OFFLINE" if not a["online"] else f"{a['applying']} ({a['reason']})")
        robots.add_row(rid, label, d["reason"] if d else "–", f"{r['decisions_per_s']:.1f}", cmd,
                       _age(c["age_s"]) if c else "–", applies)

    services = Table(title="services", title_justify="left", expand=False)
    for col in ("service", "health", "heartbeat", "counters"):
        services.add_column(col, no_wrap=col != "counters")
    for name, s in snap["services"].items():
        colour = {"ok": "green", "stale": "yellow", "degraded": "yellow"}.get(s["status"], "red")
        beat = "never" if s["heartbeat_age_s"] is None else f"{_age(s['heartbeat_age_s'])} ago"
        services.add_row(name, Text(s["status"], style=colour), beat, _counters(s["counters"]))
    parts: list[Any] = [header, robots, services]
    if snap["failures"]:
        top = list(snap["failures"].items())[:6]
        parts.append(Text("failure events: " + ", ".join(f"{k} ×{v}" for k, v in top)))
    if snap["invalid_messages"]:
        parts.append(Text("invalid messages: " + ", ".join(f"{k} ×{v}" for k, v in snap["invalid_messages"].items()),
                          style="red"))
    if processes:
        procs = Table(title="processes", title_justify="left")
        for col in ("process", "pid", "state"):
            procs.add_column(col)
        for name, pid, st in processes:
            procs.add_row(name, str(pid), Text(st, style="green" if st == "running" else "red"))
        parts.append(procs)
    return Group(*parts)


# -- `reachgate status` ----------------------------------------------------------------


async def watch(bus: Bus, status: StackStatus, *, window_s: float | None,
                on_tick: Callable[[dict[str, Any]], None] | None = None, tick_s: float = 0.25) -> dict[str, Any]:
    """Follow the stack for `window_s` seconds (None: until cancelled); the last snapshot."""
    monitor = StatusMonitor(bus, status)
    await monitor.start()
    t0 = time.monotonic()
    try:
        while window_s is None or time.monotonic() - t0 < window_s:
            monitor.poll_connection()
            if on_tick is not None:
                on_tick(status.snapshot(time.monotonic()))
            await asyncio.sleep(tick_s)
        monitor.poll_connection()
        return status.snapshot(time.monotonic())
    finally:
        await bus.close()


def status_main(*, broker_url: str, username: str | None, password: str | None, once: bool, as_json: bool,
                window_s: float, robots: tuple[str, ...] = (), services: tuple[str, ...] = (),
                tls: Any = None) -> int:
    """`reachgate status`: a live view until Ctrl-C, or one snapshot after `window_s`."""

    bus = MqttBus(url=broker_url, client_id=f"reachgate-status-{os.getpid()}", username=username, password=password,
                  tls=tls)
    status = StackStatus(broker_url=broker_url, robots=robots, services=services)
    if once or as_json:
        snap = asyncio.run(watch(bus, status, window_s=window_s))
        if as_json:
            print(json.dumps(snap, indent=2))
        else:
            from rich.console import Console

            Console().print(render(snap))
        if not snap["broker"]["connected"]:
            print(f"reachgate status: could not connect to the broker at {broker_url} in {window_s:g} s",
                  file=sys.stderr)
            return 1
        return 0
    from rich.live import Live

    with Live(render(status.snapshot(time.monotonic())), refresh_per_second=4, screen=False) as live, \
            contextlib.suppress(KeyboardInterrupt):
        asyncio.run(watch(bus, status, window_s=None, on_tick=lambda snap: live.update(render(snap))))
    return 0


class BackgroundMonitor:
    """A `StatusMonitor` on its own thread and event loop (for `reachgate up`, whose main
    thread supervises the child processes)."""

    def __init__(self, *, broker_url: str, username: str | None = None, password: str | None = None,
                 tls: Any = None, robots: tuple[str, ...] = (), services: tuple[str, ...] = ()) -> None:
        self.status = StackStatus(broker_url=broker_url, robots=robots, services=services)
        self._args = {"url": broker_url, "username": username, "password": password, "tls": tls}
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="reachgate-up-monitor",
                                        daemon=True)

    def start(self) -> BackgroundMonitor:
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stopping.set()
        self._thread.join(timeout)

    def snapshot(self) -> dict[str, Any]:
        return self.status.snapshot(time.monotonic())

    async def _main(self) -> None:

        bus = MqttBus(client_id=f"reachgate-up-monitor-{os.getpid()}", **self._args)
        monitor = StatusMonitor(bus, self.status)
        await monitor.start()
        try:
            await monitor.run(until=self._stopping.is_set)
        finally:
            await bus.close()


__all__ = ["BROKER_TOPICS", "BackgroundMonitor", "StackStatus", "StatusMonitor", "render", "status_main", "watch"]
