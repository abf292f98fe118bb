"""The supervisor restarts crashed children with backoff and stops them in order."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from shared.supervisor import Supervisor


class FakeProc:
    def __init__(self, log: list[str], name: str) -> None:
        self.returncode: int | None = None
        self.pid = 1000 + len(log)
        self._log, self._name = log, name

    def poll(self) -> int | None:
        return self.returncode

    def send_signal(self, sig: int) -> None:
        self._log.append(f"term {self._name}")
        self.returncode = -sig

    def wait(self, timeout: float | None = None) -> int:
        assert self.returncode is not None
        return self.returncode

    def kill(self) -> None:
        self.returncode = -9


def test_a_crashed_child_is_restarted_with_doubling_backoff_that_resets_when_stable():
    now = [0.0]
    said: list[str] = []
    events: list[str] = []
    procs: list[FakeProc] = []

    def spawn() -> FakeProc:
        procs.append(FakeProc(events, "reach"))
        return procs[-1]

    sup = Supervisor(say=said.append, backoff_min=0.5, backoff_max=2.0, stable_after_s=30.0, clock=lambda: now[0])
    child = sup.add("reach", spawn, log="reach.log")  # type: ignore[arg-type]
    for expected_backoff in (0.5, 1.0, 2.0, 2.0):
        procs[-1].returncode = 1
        sup.tick()
        assert child.proc is None and f"restarting in {expected_backoff:.1f} s" in said[-1]
        now[0] += expected_backoff - 0.01
        sup.tick()
        assert child.proc is None  # not before the backoff
        now[0] += 0.02
        sup.tick()
        assert child.proc is procs[-1] and "reach restarted" in said[-1]
    now[0] += 31.0  # stayed up: the next crash restarts quickly again
    procs[-1].returncode = 1
    sup.tick()
    assert "restarting in 0.5 s" in said[-1]
    assert child.restarts == 4 and child.exits == [1, 1, 1, 1, 1]


def test_stop_signals_agents_before_services_before_the_broker():
    events: list[str] = []
    sup = Supervisor(say=lambda s: None)
    for name, rank in (("broker", 2), ("reach", 1), ("agent-go2", 0), ("command", 1), ("agent-svea", 0)):
        sup.add(name, lambda n=name: FakeProc(events, n), log="x", stop_rank=rank)  # type: ignore[misc]
    sup.stop()
    assert events == ["term agent-go2", "term agent-svea", "term reach", "term command", "term broker"]


def test_children_get_sigterm_when_the_supervisor_is_killed(tmp_path: Path):
    # A parent that starts one child with die_with_parent, then is SIGKILLed: the child must
    # get SIGTERM (it writes a marker from its handler) instead of running on as an orphan.
    child_code = (
        "import signal,sys,time,pathlib\n"
        f"p=pathlib.Path({str(tmp_path / 'child')!r})\n"
        "signal.signal(signal.SIGTERM, lambda *a: (p.write_text('terminated'), sys.exit(0)))\n"
        "p.write_text('running')\n"
        "time.sleep(30)\n")
    parent_code = (
        "import subprocess,sys,time\n"
        "from shared.supervisor import die_with_parent\n"
        f"subprocess.Popen([sys.executable,'-c',{child_code!r}], preexec_fn=die_with_parent)\n"
        "time.sleep(30)\n")
    root = Path(__file__).resolve().parents[2]
    parent = subprocess.Popen([sys.executable, "-c", parent_code], cwd=root)
    marker = tmp_path / "child"
    deadline = time.monotonic() + 20
    while not (marker.exists() and marker.read_text() == "running"):
        assert time.monotonic() < deadline, "child did not start"
        time.sleep(0.05)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    while marker.read_text() != "terminated":
        assert time.monotonic() < deadline, "the child outlived its killed parent"
        time.sleep(0.05)
