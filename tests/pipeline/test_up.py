"""`reachgate up`: Mosquitto, six services and two agents as real processes."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest

from contracts import CommandPacket, Sigma

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


def test_up_runs_every_gate_as_a_process_and_both_robots_get_safe_commands(tmp_path: Path):
    # Stopped with Ctrl-C as soon as both robots got SAFE commands: eight Python processes
    # start in seconds on an idle machine and in tens of seconds on a loaded one (a fixed
    # 25 s run failed under load with no command at all, the stack still starting).
    started = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--duration", "150", "--log-dir",
                             str(tmp_path), "--scenario", "S1"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    first = proc.stdout.readline()
    port = int(re.search(r"127\.0\.0\.1:(\d+)", first).group(1))  # type: ignore[union-attr]
    safe: dict[str, int] = {"go2": 0, "svea": 0}
    unsigned: list[int] = []
    lock = threading.Lock()

    def on_message(client, userdata, msg):  # type: ignore[no-untyped-def]
        pkt = CommandPacket.from_bytes(msg.payload)
        if pkt.sigma is Sigma.SAFE:
            with lock:
                safe[pkt.robot_id] += 1
        if not pkt.signature:
            unsigned.append(pkt.seq)

    sub = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2, client_id="test-up-monitor",
                      protocol=mqtt.MQTTv5)
    sub.on_message = on_message
    sub.on_connect = lambda c, *a: c.subscribe("reachgate/robots/+/cmd")
    sub.connect("127.0.0.1", port)
    sub.loop_start()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not all(n > 5 for n in safe.values()) and proc.poll() is None:
            time.sleep(0.2)
    finally:
        sub.loop_stop()
        sub.disconnect()
        waited = time.monotonic() - started
        proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=40)
    assert proc.returncode == 0, out
    assert all(n > 5 for n in safe.values()), f"{safe} after {waited:.0f} s"
    assert "stopped" in out
    for name in ("sync", "scene", "geometry", "reasoner", "reach", "command", "agent-go2", "agent-svea"):
        log = tmp_path / f"{name}.log"
        lines = log.read_text().splitlines()
        # Every line of every process is one JSON object (paho's thread included).
        bad = [line for line in lines if not _is_json_object(line)]
        assert not bad, f"{name}.log has non-JSON lines: {bad[:3]}"
        assert any(json.loads(line).get("event") == "service_stopped" for line in lines), f"{name} did not stop cleanly"
    # Commands are signed end to end, and the agents accepted them (they verify first).
    assert not unsigned, f"unsigned command packets: {unsigned[:5]}"
    for robot in ("go2", "svea"):
        events = [json.loads(line) for line in (tmp_path / f"agent-{robot}.log").read_text().splitlines()]
        refused = [e for e in events if e.get("reason") in ("unsigned_command", "bad_signature")]
        assert not refused, refused[:3]
        assert not any(e.get("event") == "commands_unauthenticated" for e in events)


def _is_json_object(line: str) -> bool:
    try:
        return isinstance(json.loads(line), dict)
    except json.JSONDecodeError:
        return False
