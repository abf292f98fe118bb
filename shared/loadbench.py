"""`reachgate bench load`: the server's services as OS processes over a Mosquitto started
here, N simulated robots publishing at their configured rates (30 Hz decision cycle), and
numbers for what a lab would notice as the team grows.

Measured (after a warm-up, over `--seconds`):
- `decision_rate_hz`: decisions per robot per second (the reach gate's output, mean over
  robots; the cycle rate is 30 Hz);
- `gate_p50_ms`: the reach gate's own time per decision (`reach_in` → `reach_out` marks);
- `e2e_p50_ms` / `e2e_p99_ms`: oldest robot stamp the decision used → command packet
  received by a client on the broker (what a robot would see), one machine, one clock;
- `rss_growth_pct`: largest growth of a service's resident memory over the measurement;
- `lost_commands`: decisions for which no command packet arrived;
- `in_time_pct`: the share of those command packets that arrived within their own
  T_valid of the state they were computed from (what a robot could still act on: a
  command older than that is refused as stale). A high decision rate on old packets
  shows here, not in `decision_rate_hz`;
- `translating_pct`, `withheld`: the share of decisions that approve driving (a moving
  label with v ≠ 0), and the others by reason: a fast gate for a team that stands still
  is not the load this bench is about, and this says which it measured;
- `synced_hz`, `synced_decided_pct`, `dropped`: where decisions were lost, if they were:
  the team packets the sync gate published, the share of them reach decided, and every
  service's `dropped.*` counters grown over the window (from the 1 Hz heartbeats), e.g.
  `reach/dropped.superseded.pipeline.synced`: packets replaced in reach's mailbox before it took
  them.

The monitor reads only the fields it measures from each payload (orjson, no contract
validation): it shares the cores with what it measures, and the robots' agents validate
every command they act on anyway.

The robots live in one extra process (`python -m shared.loadbench robots ...`): on a real
team every robot has its own computer, so their agents are kept off the server's process
list; here they share the same two cores, which the numbers include.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import orjson
import yaml

from contracts import DecisionLabel
from contracts import topics as T
from services.agent.service import RobotAgent, agent_will
from services.agent.transport import PahoBus
from services.settings import load_settings
from shared.clock import SystemClock
from shared.logs import configure_logging
from shared.process import free_port, start_mosquitto, write_lab_config
from shared.runtime import serve_forever
from shared.sim.scenario import load_scenario
from shared.sim.standalone import StandaloneSimRobot
from shared.stack import SERVICES
from shared.supervisor import Supervisor, die_with_parent

ROOT = Path(__file__).resolve().parent.parent


def team_scenario(n: int) -> dict[str, Any]:
    """A 60 m hall with one camera robot (Go2) and n-1 SVEAs in parallel lanes 1.6 m apart,
    each with a goal 40 m ahead, so every robot keeps moving for the whole run."""
    if n < 1:
        raise ValueError(f"--robots: expected at least 1, got {n}")
    width = 1.6 * n + 4.0
    lanes = [2.0 + 1.6 * i for i in range(n)]
    cam_lane = lanes[n // 2]
    robots: list[dict[str, Any]] = [{
        "id": "go2", "platform": "go2", "start": {"x": 2.0, "y": cam_lane, "theta": 0.0},
        "goal": [42.0, cam_lane], "camera": True, "footprint_radius": 0.38, "v_max": 0.6, "omega_max": 1.0,
        "calibration": {"camera_id": "front", "width": 640, "height": 480, "fx": 380.0, "fy": 380.0,
                        "cx": 320.0, "cy": 240.0, "mount_xyz": [0.28, 0.0, 0.36], "mount_ypr": [0.0, 0.10, 0.0]},
    }]
    others = [y for y in lanes if y != cam_lane]
    for i, y in enumerate(others):
        robots.append({"id": f"svea{i + 1}", "platform": "svea", "start": {"x": 2.0, "y": y, "theta": 0.0},
                       "goal": [42.0, y], "camera": False, "footprint_radius": 0.30, "v_max": 0.6,
                       "omega_max": 1.0,
                       "dynamics": {"wheelbase": 0.32, "steer_max": 0.5, "tau_v": 0.18, "tau_steer": 0.12}})
    hall = [[0.0, 0.0], [60.0, 0.0], [60.0, width], [0.0, width]]
    return {
        "name": f"load{n}", "description": f"bench load: {n} robots in parallel lanes", "cycles": 1_000_000,
        "rate_hz": 30, "seed": 1,
        "walls": [{"segment": [hall[i], hall[(i + 1) % 4]]} for i in range(4)],
        "floor": [{"name": "hall", "polygon": hall}],
        # The hall is the lab's mapped floor, with nobody in it (the site rule the paper's
        # trials declare): without a map the SVEAs would only ever wait for the Go2 to look
        # at their lanes (`unobserved_space`), and a team standing still is not the load.
        "map": {"known_free": [hall], "known_objects": "all", "known_free_clears_people": True},
        "robots": robots,
    }


class Recorder:
    """Decisions and command packets as a robot-side client sees them."""

    def __init__(self, port: int) -> None:
        import paho.mqtt.client as mqtt

        self.lock = threading.Lock()
        self.measuring = False
        self.seen: set[str] = set()
        #: (robot, cycle) of every measured decision → does it approve driving (v ≠ 0)?
        self.decisions: dict[tuple[str, int], bool] = {}
        #: Measured decisions that do not, by reason (`_reason_key`).
        self.withheld: dict[str, int] = {}
        self.commands: dict[tuple[str, int], float] = {}
        self.e2e: list[float] = []
        self.in_time: list[bool] = []
        self.gate: list[float] = []
        #: Cycle ids of the synced packets published while measuring (what reach was offered).
        self.synced: set[int] = set()
        #: The newest heartbeat counters of each service (`service/instance`).
        self.health: dict[str, dict[str, int]] = {}
        c = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2, client_id="reachgate-bench-load",
                        protocol=mqtt.MQTTv5)
        c.on_connect = lambda cl, *a: cl.subscribe([(T.ALL_DECISIONS, 0), (T.ALL_COMMANDS, 0), (T.SYNCED, 0),
                                                    (T.ALL_HEALTH, 0)])
        c.on_message = self._on_message
        c.connect("127.0.0.1", port)
        c.loop_start()
        self._client = c

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        now = time.time()
        if msg.topic == T.SYNCED:
            if self.measuring:
                with self.lock:
                    self.synced.add(orjson.loads(msg.payload)["cycle_id"])
            return
        if T.matches(T.ALL_HEALTH, msg.topic):
            h = orjson.loads(msg.payload)
            with self.lock:
                self.health[f"{h['service']}/{h['instance']}"] = h["counters"]
            return
        if msg.topic.startswith("reachgate/pipeline/decision/"):
            d = orjson.loads(msg.payload)
            self.seen.add(d["robot_id"])
            if not self.measuring:
                return
            drives = DecisionLabel(d["label"]).moves and d["u_safe"]["v"] != 0.0
            with self.lock:
                self.decisions[(d["robot_id"], d["cycle_id"])] = drives
                if not drives:
                    reason = _reason_key(d["reason"])
                    self.withheld[reason] = self.withheld.get(reason, 0) + 1
                m = d["trace"]["marks"]
                if "reach_in" in m and "reach_out" in m:
                    self.gate.append((m["reach_out"] - m["reach_in"]) * 1e3)
        else:
            p = orjson.loads(msg.payload)
            m = p["trace"]["marks"]
            if "reach_out" not in m:
                return  # a HOLD for a failure event, not a decision
            with self.lock:
                # Commands are kept after the window too: the last decisions' commands are
                # still on their way when it closes.
                self.commands[(p["robot_id"], p["cycle_id"])] = now
                if self.measuring and "sensor" in m:
                    age = now - m["sensor"]
                    self.e2e.append(age * 1e3)
                    self.in_time.append(age <= p["T_valid"])

    def counters(self) -> dict[str, dict[str, int]]:
        with self.lock:
            return {k: dict(v) for k, v in self.health.items()}

    def close(self) -> None:
        self._client.loop_stop()
        self._client.disconnect()


def _dropped(before: dict[str, dict[str, int]], after: dict[str, dict[str, int]]) -> dict[str, int]:
    """`dropped.*` counters of every service, grown over the window (from their 1 Hz
    heartbeats: the window's edges are a second coarse), e.g. `reach/dropped.superseded.pipeline.synced`."""
    out: dict[str, int] = {}
    for svc, counters in sorted(after.items()):
        for name, value in sorted(counters.items()):
            grown = value - before.get(svc, {}).get(name, 0)
            if name.startswith("dropped.") and grown > 0:  # instances of one service summed
                key = f"{svc.split('/')[0]}/{name}"
                out[key] = out.get(key, 0) + grown
    return out


def _reason_key(reason: str) -> str:
    """A decision's reason without its free text: `scene_invalid:sync_violation` stays,
    `reapproval_dwell: withheld 0.21s ago < 0.30s` is `reapproval_dwell`."""
    head, _, rest = reason.partition(":")
    code = rest.split(":", 1)[0]
    return f"{head}:{code}" if code and " " not in code else head


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * (len(xs) - 1) + 0.5))]


def run_load(n: int, seconds: float, *, warmup: float = 90.0, settle: float = 3.0,
             workdir: Path | None = None) -> dict[str, Any]:

    tmp = Path(workdir or tempfile.mkdtemp(prefix="reachgate-load-"))
    tmp.mkdir(parents=True, exist_ok=True)
    scenario = tmp / f"load{n}.yaml"
    scenario.write_text(yaml.safe_dump(team_scenario(n), sort_keys=False))
    config = write_lab_config(str(scenario), tmp / "reachgate.yaml")
    port = free_port()
    broker = start_mosquitto(port, tmp)
    env = {**os.environ, "REACHGATE_CONFIG": str(config), "REACHGATE_BROKER_URL": f"mqtt://127.0.0.1:{port}",
           "REACHGATE_LOG_LEVEL": "warning"}
    sup = Supervisor(say=lambda line: print(line, file=sys.stderr))
    sup.adopt("mosquitto", broker, lambda: start_mosquitto(port, tmp), log=str(tmp / "mosquitto.log"), stop_rank=2)

    def spawn(name: str, argv: list[str]) -> Callable[[], subprocess.Popen[bytes]]:
        def go() -> subprocess.Popen[bytes]:
            with open(tmp / f"{name}.log", "ab") as log:
                return subprocess.Popen([sys.executable, *argv], env=env, cwd=ROOT, stdout=log,
                                        stderr=subprocess.STDOUT, preexec_fn=die_with_parent)
        return go

    services = {name: sup.add(name, spawn(name, ["-m", "shared.cli", "serve", name]), log=str(tmp / f"{name}.log"))
                for name in SERVICES}
    sup.add("robots", spawn("robots", ["-m", "shared.loadbench", "robots", "--scenario", str(scenario)]),
            log=str(tmp / "robots.log"), stop_rank=0)
    rec = Recorder(port)
    try:
        # Warm-up: until every robot has had a decision (processes import numpy, OpenCV,
        # shapely...: seconds on a loaded machine), then `settle` more seconds.
        deadline = time.monotonic() + warmup
        while time.monotonic() < deadline and not set(_robot_ids(n)) <= rec.seen:
            sup.tick()
            time.sleep(0.2)
        if not set(_robot_ids(n)) <= rec.seen:
            raise RuntimeError(f"bench load: no decision for {sorted(set(_robot_ids(n)) - rec.seen)} after "
                               f"{warmup:.0f} s of warm-up (logs in {tmp})")
        settle_until = time.monotonic() + settle
        while time.monotonic() < settle_until:
            sup.tick()
            time.sleep(0.2)
        rss0 = {name: _rss_kb(c.proc.pid) for name, c in services.items() if c.proc is not None}
        counters0 = rec.counters()
        rec.measuring = True
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            sup.tick()
            time.sleep(0.2)
        rec.measuring = False
        elapsed = time.monotonic() - t0
        counters1 = rec.counters()
        rss1 = {name: _rss_kb(c.proc.pid) for name, c in services.items() if c.proc is not None}
        time.sleep(0.5)  # commands for the last decisions are still on their way
    finally:
        rec.close()
        sup.stop()
    with rec.lock:
        per_robot: dict[str, int] = {}
        for rid, _ in rec.decisions:
            per_robot[rid] = per_robot.get(rid, 0) + 1
        lost = sum(1 for key in rec.decisions if key not in rec.commands)
        growth = [100.0 * (rss1[k] - rss0[k]) / rss0[k] for k in rss0 if rss0[k] and k in rss1]
        restarts = {c.name: c.restarts for c in sup.children if c.restarts}
        # Which synced cycles reach decided: a cycle it never decided for any robot was
        # replaced in its mailbox by a newer one (reach busy or not scheduled).
        decided_cycles = {cycle for _, cycle in rec.decisions}
        return {
            "robots": n,
            "seconds": round(elapsed, 1),
            "decision_rate_hz": round(statistics.fmean(per_robot.get(r, 0) for r in _robot_ids(n)) / elapsed, 2),
            "decision_rate_min_hz": round(min(per_robot.get(r, 0) for r in _robot_ids(n)) / elapsed, 2),
            "gate_p50_ms": round(_pct(rec.gate, 0.5), 2),
            "e2e_p50_ms": round(_pct(rec.e2e, 0.5), 1),
            "e2e_p99_ms": round(_pct(rec.e2e, 0.99), 1),
            "rss_growth_pct": round(max(growth, default=0.0), 2),
            "lost_commands": lost,
            "in_time_pct": round(100.0 * statistics.fmean(rec.in_time), 1) if rec.in_time else 0.0,
            "translating_pct": round(100.0 * statistics.fmean(rec.decisions.values()), 1) if rec.decisions else 0.0,
            "withheld": dict(sorted(rec.withheld.items(), key=lambda kv: -kv[1])),
            "synced_hz": round(len(rec.synced) / elapsed, 2),
            "synced_decided_pct": (round(100.0 * len(rec.synced & decided_cycles) / len(rec.synced), 1)
                                   if rec.synced else 0.0),
            "dropped": _dropped(counters0, counters1),
            "decisions_per_robot": per_robot,
            "restarts": restarts,
            "logs": str(tmp),
        }


def _robot_ids(n: int) -> list[str]:
    return ["go2", *[f"svea{i + 1}" for i in range(n - 1)]]


async def _robots_main(scenario: str) -> None:
    """Every robot of `scenario`: a simulated robot and its agent with its own MQTT client."""

    settings = load_settings(None)
    configure_logging(settings.log_level)
    clock = SystemClock()
    pairs = []
    steppers = []
    for spec in load_scenario(scenario).robots:
        robot = StandaloneSimRobot(scenario, spec.id, clock)
        steppers.append(asyncio.create_task(robot.run()))
        agent = RobotAgent(spec.id, robot, settings.robots[spec.id])
        bus = PahoBus(url=settings.broker_url, client_id=f"reachgate-agent-{spec.id}", will=agent_will(spec.id),
                      max_payload=settings.max_payload)
        pairs.append((agent, bus))
    try:
        await serve_forever(pairs, clock)
    finally:
        for t in steppers:
            t.cancel()


def bench_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate bench load", description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=2, help="team size (one camera robot + N-1 SVEAs)")
    p.add_argument("--seconds", type=float, default=20.0, help="measurement time after the warm-up")
    p.add_argument("--warmup", type=float, default=90.0,
                   help="longest wait for every robot's first decision before measuring (s)")
    p.add_argument("--settle", type=float, default=3.0, help="seconds after that before measuring")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--workdir", help="keep logs and configs here (default: a temp dir)")
    args = p.parse_args(argv)
    if args.robots < 1:
        p.error(f"--robots: expected at least 1, got {args.robots}")
    if not args.seconds > 0:
        p.error(f"--seconds: expected a positive number, got {args.seconds}")
    out = run_load(args.robots, args.seconds, warmup=args.warmup, settle=args.settle,
                   workdir=Path(args.workdir) if args.workdir else None)
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>22}: {v}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["robots"]:
        p = argparse.ArgumentParser(prog="python -m shared.loadbench robots")
        p.add_argument("--scenario", required=True)
        args = p.parse_args(argv[1:])
        with contextlib.suppress(KeyboardInterrupt):
            asyncio.run(_robots_main(args.scenario))
        return 0
    return bench_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
