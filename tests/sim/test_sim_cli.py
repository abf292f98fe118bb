"""`reachgate sim` as `make demo` runs it: a progress bar and the table, logs in OUT/logs/."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from shared.stack import SERVICES

ROOT = Path(__file__).resolve().parents[2]
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b\][^\x07]*\x07")
# `make demo` is `reachgate sim --scenario S3 --out runs/demo`; a short duration here.
DEMO = [sys.executable, "-m", "shared.cli", "sim", "--scenario", "S3", "--duration", "2"]

pytestmark = pytest.mark.slow


def _on_a_terminal(argv: list[str]) -> tuple[int, str]:
    """Run argv with stdout and stderr on a pseudo-terminal (200 columns), as in a shell."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 50, 200, 0, 0))
    env = {**os.environ, "TERM": "xterm", "PYTHONPATH": str(ROOT)}
    for name in ("NO_COLOR", "COLUMNS", "LINES", "TTY_COMPATIBLE", "TTY_INTERACTIVE"):
        env.pop(name, None)  # the terminal alone decides, as in a user's shell
    proc = subprocess.Popen(argv, cwd=ROOT, stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=120), b"".join(chunks).decode("utf-8", "replace")


def _screen_lines(raw: str) -> list[str]:
    text = ANSI.sub("", raw).replace("\r\n", "\n")
    lines = []
    for line in text.split("\n"):
        # A redrawn bar: keep what the terminal finally shows on that line.
        shown = [part for part in line.split("\r") if part.strip()]
        lines.append(shown[-1].rstrip() if shown else "")
    return [line for line in lines if line.strip()]


def _assert_only_bar_and_table(lines: list[str], bar: re.Pattern[str] | None) -> None:
    if bar is not None:
        assert any(bar.search(line) for line in lines), "no progress bar in:\n" + "\n".join(lines)
    assert any(line.startswith("reachgate simulated lab") for line in lines), "no table title"
    assert any(line.startswith("│S3") for line in lines), "no S3 row in the table"
    table = re.compile(r"^[┏┃┡│└╇┩━┗]|^reachgate simulated lab|^r\(conf, risk\)")
    after = re.compile(r"^outputs: |^Warnings:$|^  - S3: ")
    for line in lines:
        assert not line.lstrip().startswith("{"), f"a JSON log line reached the terminal: {line}"
        assert (bar is not None and bar.search(line)) or table.search(line) or after.search(line), f"unexpected output line: {line!r}"


def _assert_logs_hold_the_services(out: Path) -> None:
    log = out / "logs" / "sim.log"
    records = [json.loads(line) for line in log.read_text().splitlines()]  # every line JSON
    started = {r.get("service") for r in records if r["event"] == "service_started"}
    stopped = {r.get("service") for r in records if r["event"] == "service_stopped"}
    assert set(SERVICES) <= started and set(SERVICES) <= stopped
    assert all(r.get("scenario") == "S3" for r in records if r["event"] == "service_started")


def test_sim_on_a_terminal_prints_the_bar_the_table_and_warnings_only(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    rc, raw = _on_a_terminal([*DEMO, "--out", str(out)])
    assert rc == 0, raw
    lines = _screen_lines(raw)
    _assert_only_bar_and_table(lines, re.compile(r"^S3 .*━.* 60/60 cycles"))
    # Two seconds cannot reach the goal: said in words, after the table.
    warn = lines.index("Warnings:")
    assert lines[warn - 1].startswith("outputs: ")
    assert any(re.match(r"  - S3: go2 did not reach its goal in 2\.0 s simulated", line) for line in lines[warn:])
    assert (out / "report.json").exists() and list((out / "figures").glob("*.png"))
    _assert_logs_hold_the_services(out)


def test_sim_piped_prints_one_progress_line_and_the_table(tmp_path: Path) -> None:
    out = tmp_path / "ci"
    proc = subprocess.run([*DEMO, "--no-figures", "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == "reachgate sim: S3 (60 cycles) …"
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    _assert_only_bar_and_table(lines, None)
    assert lines[0].startswith("reachgate simulated lab")
    _assert_logs_hold_the_services(out)


def test_sim_verbose_shows_the_service_logs_live(tmp_path: Path) -> None:
    out = tmp_path / "verbose"
    proc = subprocess.run([*DEMO, "--no-figures", "--verbose", "--duration", "0.5", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    live = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("{")]
    assert {r.get("service") for r in live if r["event"] == "service_started"} >= set(SERVICES)
    _assert_logs_hold_the_services(out)
