"""`reachgate up`: Mosquitto, six services and two agents as real processes."""

from __future__ import annotations

import json
import re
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
    proc = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--duration", "25", "--log-dir",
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
        deadline = time.monotonic() + 24
        while time.monotonic() < deadline and not all(n > 5 for n in safe.values()):
            time.sleep(0.2)
    finally:
        sub.loop_stop()
        sub.disconnect()
    out, _ = proc.communicate(timeout=40)
    assert proc.returncode == 0, out
    assert all(n > 5 for n in safe.values()), safe
    assert "stopped" in out
    for name in ("sync", "scene", "geometry", "reasoner", "reach", "command", "agent-go2", "agent-svea"):
        log = tmp_path / f"{name}.log"
        lines = [json.loads(line) for line in log.read_text().splitlines() if line.startswith("{")]
        assert any(e.get("event") == "service_stopped" for e in lines), f"{name} did not stop cleanly"
    # Commands are signed end to end, and the agents accepted them (they verify first).
    assert not unsigned, f"unsigned command packets: {unsigned[:5]}"
    for robot in ("go2", "svea"):
        events = [json.loads(line) for line in (tmp_path / f"agent-{robot}.log").read_text().splitlines()
                  if line.startswith("{")]
        refused = [e for e in events if e.get("reason") in ("unsigned_command", "bad_signature")]
        assert not refused, refused[:3]
        assert not any(e.get("event") == "commands_unauthenticated" for e in events)
