"""`reachgate status` against a stack started elsewhere: real Mosquitto, real processes."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from contracts import DecisionLabel
from shared.stack import SERVICES

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "200"}


def _status(port: int, *flags: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "shared.cli", "status", "--broker", f"mqtt://127.0.0.1:{port}",
                           *flags], cwd=ROOT, capture_output=True, text=True, timeout=60, env=ENV)


def test_status_shows_both_robots_decisions_and_every_service_of_a_running_stack(tmp_path: Path) -> None:
    up = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--duration", "60", "--log-dir", str(tmp_path),
                           "--scenario", "S1"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=ENV)
    try:
        assert up.stdout is not None
        port = int(re.search(r"127\.0\.0\.1:(\d+)", up.stdout.readline()).group(1))  # type: ignore[union-attr]
        deadline = time.monotonic() + 40
        snap: dict = {}
        while time.monotonic() < deadline:
            proc = _status(port, "--json", "--window", "2")
            assert proc.returncode == 0, proc.stderr
            snap = json.loads(proc.stdout)
            robots = snap["robots"]
            if all({"decision", "command", "agent"} <= set(robots.get(r, {})) and robots[r]["decisions_per_s"] > 1
                   for r in ("go2", "svea")):
                break
        assert snap["broker"]["connected"] and snap["broker"]["version"].startswith("mosquitto")
        for rid in ("go2", "svea"):
            r = snap["robots"][rid]
            assert DecisionLabel(r["decision"]["label"]) and r["decision"]["reason"]
            assert r["decision"]["age_s"] < 1.0  # 30 Hz decisions, seen live
            assert r["command"]["seq"] >= 0 and r["command"]["age_s"] < 1.5
            assert r["agent"]["online"] is True
        assert set(SERVICES) <= set(snap["services"])
        assert all(snap["services"][s]["status"] == "ok" for s in SERVICES), snap["services"]
        assert snap["services"]["reach"]["counters"]["published.pipeline.decision"] > 0

        text = _status(port, "--once", "--window", "2")
        assert text.returncode == 0, text.stderr
        rows = {m.group(1): m.group(2) for m in re.finditer(r"│ (go2|svea)\s+│ (\w+) \(", text.stdout)}
        assert set(rows) == {"go2", "svea"} and all(DecisionLabel(v) for v in rows.values()), text.stdout
        assert re.search(r"broker mqtt://127\.0\.0\.1:\d+: connected", text.stdout)
        assert all(re.search(rf"│ {s}\s+│ ok", text.stdout) for s in SERVICES), text.stdout
    finally:
        up.send_signal(signal.SIGINT)
        out, _ = up.communicate(timeout=40)
    assert up.returncode == 0, out


def test_status_without_a_broker_says_so_and_fails(tmp_path: Path) -> None:
    from shared.process import free_port

    proc = _status(free_port(), "--json", "--window", "1")
    assert proc.returncode == 1
    assert json.loads(proc.stdout)["broker"]["connected"] is False
    assert "could not connect to the broker at mqtt://127.0.0.1:" in proc.stderr


def test_up_on_a_terminal_shows_the_live_view_of_the_stack_it_started(tmp_path: Path) -> None:
    import fcntl
    import pty
    import select
    import struct
    import termios

    from tests.sim.test_sim_cli import ANSI

    labels = "|".join(label.value for label in DecisionLabel)
    robot_rows = [re.compile(rf"│ {rid}\s+│ ({labels}) \(\d+\.\d s ago\)") for rid in ("go2", "svea")]
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 60, 200, 0, 0))
    up = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--duration", "90", "--log-dir", str(tmp_path),
                           "--scenario", "S1"], cwd=ROOT, stdin=slave, stdout=slave, stderr=slave,
                          env={**ENV, "TERM": "xterm"})
    os.close(slave)
    raw = b""
    seen = False
    deadline = time.monotonic() + 75
    try:
        while True:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # the child closed the terminal
                    break
                if not chunk:
                    break
                raw += chunk
            # The last frame drawn so far: both robots with a decision, every service ok.
            frame = ANSI.sub("", raw.decode("utf-8", "replace")).split("broker mqtt://")[-1]
            if not seen and all(p.search(frame) for p in robot_rows) and \
                    all(re.search(rf"│ {s}\s+│ ok", frame) for s in SERVICES):
                seen = True
                up.send_signal(signal.SIGINT)  # Ctrl-C, as a user would
            if time.monotonic() > deadline and up.poll() is None:
                up.send_signal(signal.SIGINT)
                deadline = float("inf")
    finally:
        os.close(master)
        rc = up.wait(timeout=40)
    screen = ANSI.sub("", raw.decode("utf-8", "replace"))
    assert seen, screen[-4000:]
    assert rc == 0, screen[-2000:]
    assert re.search(r"connected for \d+\.\d s \(version mosquitto", screen)
    assert re.search(r"│ agent-go2\s+│ \d+\s+│ running", screen)
    assert "reachgate up: stopped" in screen
