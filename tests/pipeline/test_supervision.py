"""`reachgate up` supervises: a killed service, agent or broker is restarted; meanwhile
the robots hold on their own (their commands expire and the agents stop them); motion
resumes after recovery; and at the end no agent exits while its robot moves."""

from __future__ import annotations

import datetime as dt
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest

from contracts import AgentStatus, CommandPacket, Sigma
from tests.jsonl import json_objects

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


class Monitor:
    """Every command packet, with the wall time it arrived."""

    def __init__(self, port: int) -> None:
        self.lock = threading.Lock()
        self.packets: list[tuple[float, CommandPacket]] = []
        self.status: dict[str, AgentStatus] = {}
        self.online_at: dict[str, float] = {}  # when each agent last said it is online
        c = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2, client_id="test-supervision",
                        protocol=mqtt.MQTTv5)
        c.on_message = self._on_message
        c.on_connect = lambda cl, *a: cl.subscribe([("reachgate/robots/+/cmd", 0), ("reachgate/robots/+/status", 0)])
        c.reconnect_delay_set(0.2, 1.0)
        c.connect("127.0.0.1", port)
        c.loop_start()
        self.c = c

    def _on_message(self, client, userdata, msg):  # type: ignore[no-untyped-def]
        with self.lock:
            if msg.topic.endswith("/cmd"):
                self.packets.append((time.time(), CommandPacket.from_bytes(msg.payload)))
            elif msg.payload:
                st = AgentStatus.from_bytes(msg.payload)
                self.status[st.robot_id] = st
                if st.online and not msg.retain:
                    self.online_at[st.robot_id] = time.time()

    def safe_since(self, t0: float) -> dict[str, int]:
        with self.lock:
            out = {"go2": 0, "svea": 0}
            for t, p in self.packets:
                if t >= t0 and p.sigma is Sigma.SAFE:
                    out[p.robot_id] += 1
            return out

    def decided_since(self, t0: float) -> dict[str, int]:
        """Packets composed from a reach decision (they carry the cycle's latency trace),
        as opposed to HOLDs the command service sends for failure events."""
        with self.lock:
            out = {"go2": 0, "svea": 0}
            for t, p in self.packets:
                if t >= t0 and "reach_out" in p.trace.marks:
                    out[p.robot_id] += 1
            return out

    def wait_for_pipeline(self, t0: float, timeout: float) -> None:
        """Every gate works again: both robots get decisions (SAFE where the scene allows;
        in S1 a robot that reached its goal rightly holds)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(n >= 3 for n in self.decided_since(t0).values()):
                return
            time.sleep(0.1)
        raise AssertionError(f"no decisions for both robots after recovery: {self.decided_since(t0)}")

    def wait_for_agent(self, robot: str, t0: float, timeout: float) -> None:
        """Until the robot's agent says it is online after `t0` (a restarted agent is up:
        on two loaded cores its start-up alone took more than the 5 s the test once gave)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if self.online_at.get(robot, 0.0) > t0:
                    return
            time.sleep(0.1)
        raise AssertionError(f"the {robot} agent did not come back online")

    def wait_for_motion(self, t0: float, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(n >= 3 for n in self.safe_since(t0).values()):
                return
            time.sleep(0.1)
        raise AssertionError(f"no SAFE commands for both robots: {self.safe_since(t0)}")

    def wait_until_a_robot_moves(self, timeout: float = 20.0) -> None:
        """Until some robot's newest command is SAFE and fresh (so a kill lands mid-motion)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                last = {p.robot_id: (t, p) for t, p in self.packets}
            if any(p.sigma is Sigma.SAFE and time.time() - t < 0.2 for t, p in last.values()):
                return
            time.sleep(0.02)

    def close(self) -> None:
        self.c.loop_stop()
        self.c.disconnect()


def _events(log: Path) -> list[dict]:
    return json_objects(log, only_objects=True)  # the agent may be mid-line: whole lines only


def _wall(event: dict) -> float:
    return dt.datetime.fromisoformat(event["timestamp"].replace("Z", "+00:00")).timestamp()


def test_killed_processes_are_restarted_robots_hold_meanwhile_and_stop_on_exit(tmp_path: Path):
    proc = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--duration", "150", "--log-dir",
                             str(tmp_path), "--scenario", "S1"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    lines: list[str] = []
    pids: dict[str, int] = {}
    port = 0
    for _ in range(12):
        line = proc.stdout.readline()
        lines.append(line)
        if m := re.search(r"127\.0\.0\.1:(\d+)", line):
            port = int(m.group(1))
        if m := re.match(r"\s+(\S+)\s+pid (\d+)", line):
            pids[m.group(1)] = int(m.group(2))
        if m := re.search(r"started here, pid (\d+)", line):
            pids["mosquitto"] = int(m.group(1))
        if line.startswith(("Stopping", "Ctrl-C")):
            break
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    monitor = Monitor(port)
    kills: dict[str, float] = {}
    try:
        monitor.wait_for_motion(time.time(), 60)
        for victim in ("reach", "command", "agent-svea"):
            monitor.wait_until_a_robot_moves()
            kills[victim] = time.time()
            os.kill(pids[victim], signal.SIGKILL)
            time.sleep(3.0)  # let the outage outlast every command in force (T_valid ≤ 2 s)
            if victim.startswith("agent-"):
                monitor.wait_for_agent(victim.removeprefix("agent-"), kills[victim], 30)
            monitor.wait_for_pipeline(time.time(), 30)
            print(f"recovery {victim}: decisions for both robots {time.time() - kills[victim]:.1f} s after the kill")
        # The broker itself: restarted on the same port, every client reconnects.
        kills["mosquitto"] = time.time()
        os.kill(pids["mosquitto"], signal.SIGKILL)
        time.sleep(2.0)
        monitor.wait_for_pipeline(time.time(), 40)
        print(f"recovery mosquitto: decisions for both robots {time.time() - kills['mosquitto']:.1f} s after the kill")
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the clean stop, agents first
        proc.wait(timeout=60)
        reader.join(timeout=5)
        time.sleep(0.5)
    finally:
        monitor.close()
        if proc.poll() is None:
            proc.terminate()  # `up` stops its children (agents first)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stdout.close()
    text = "".join(lines)
    assert proc.returncode == 0, text
    for victim in kills:
        assert re.search(rf"{victim} exited with status -9; restarting", text), text
        assert re.search(rf"{victim} restarted", text), text
    # While reach or command were dead, each robot that had a command in force stopped on
    # its own no later than that command's T_valid after it was sent (the robot that had
    # already reached its goal was standing still).
    moving_at_kill = 0
    for victim in ("reach", "command"):
        t_kill = kills[victim]
        for robot in ("go2", "svea"):
            before = [(t, p) for t, p in monitor.packets if p.robot_id == robot and t <= t_kill]
            assert before, f"no command to {robot} before {victim} was killed"
            t_last, last = before[-1]
            if last.sigma is not Sigma.SAFE or t_last + last.T_valid < t_kill:
                continue
            moving_at_kill += 1
            stops = [e for e in _events(tmp_path / f"agent-{robot}.log")
                     if e.get("event") == "zero_velocity" and t_kill - 0.5 <= _wall(e) <= t_kill + 4.0]
            assert stops, f"{robot} did not stop while {victim} was down"
            # (By expiry, or earlier by a HOLD the command service sends for the failure
            # events the outage causes.) The guard's own timing is unit-tested on a simulated clock; here the bound
            # allows for the OS scheduling the agent's 20 Hz watchdog on a loaded machine.
            assert _wall(stops[0]) <= t_last + last.T_valid + 1.0, (robot, victim, stops[0])
    assert moving_at_kill >= 1, "no robot was moving when a service was killed: the check saw nothing"
    # The clean stop: every agent commanded zero before exiting and says offline, retained.
    for robot in ("go2", "svea"):
        events = _events(tmp_path / f"agent-{robot}.log")
        assert any(e.get("event") == "stopped_on_exit" for e in events), f"{robot}: no stop on exit"
        # The last status it published (retained) says offline, not "online forever".
        assert robot in monitor.status and not monitor.status[robot].online, monitor.status.get(robot)
