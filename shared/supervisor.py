"""Supervision for `reachgate up`: restart what crashed, watch the broker, stop in order.

- A child process that exits while the stack runs is restarted after a backoff (0.5 s,
  doubling up to 10 s, back to 0.5 s once it has stayed up 30 s); every exit and restart
  is printed with the child's log file. Meanwhile the robots hold on their own: their
  commands expire within T_valid and their agents stop them (DESIGN rule 6).
- The broker started here is supervised the same way, on the same port; every client
  reconnects by itself with its bus backoff and re-subscribes.
- Stopping: agents first (each commands its stop and says offline before it exits), then
  the services, then the broker; so no agent exits while its robot moves and none is
  left without a server.

Never decides anything about motion; it only keeps processes alive.
"""

from __future__ import annotations

import contextlib
import ctypes
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

Spawn = Callable[[], "subprocess.Popen[bytes]"]

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """`preexec_fn` for children: SIGTERM them when the supervisor dies, even by SIGKILL,
    so an agent always gets to command its stop and no orphaned stack keeps running
    (Linux; elsewhere a no-op)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class Child:
    name: str
    spawn: Spawn
    log: str
    #: Stopped first (agents) or last (the broker): lower stops earlier.
    stop_rank: int = 1
    proc: subprocess.Popen[bytes] | None = None
    started_at: float = 0.0
    restart_at: float | None = None
    backoff: float = 0.0
    restarts: int = 0
    exits: list[int] = field(default_factory=list)


class Supervisor:
    def __init__(self, *, say: Callable[[str], None] | None = None, backoff_min: float = 0.5,
                 backoff_max: float = 10.0, stable_after_s: float = 30.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.children: list[Child] = []
        self._say = say or _say
        self._backoff = (backoff_min, backoff_max)
        self._stable = stable_after_s
        self._clock = clock

    def add(self, name: str, spawn: Spawn, *, log: str, stop_rank: int = 1, start: bool = True) -> Child:
        child = Child(name, spawn, log, stop_rank, backoff=self._backoff[0])
        self.children.append(child)
        if start:
            self._start(child)
        return child

    def adopt(self, name: str, proc: subprocess.Popen[bytes], spawn: Spawn, *, log: str,
              stop_rank: int = 1) -> Child:
        """Supervise a process that is already running (the broker started before the rest)."""
        child = self.add(name, spawn, log=log, stop_rank=stop_rank, start=False)
        child.proc, child.started_at = proc, self._clock()
        return child

    def _start(self, child: Child) -> None:
        child.proc = child.spawn()
        child.started_at = self._clock()
        child.restart_at = None

    def tick(self) -> None:
        """Notice exits and restart children whose backoff has passed. Call it often."""
        now = self._clock()
        for c in self.children:
            if c.proc is not None and c.proc.poll() is not None:
                code = c.proc.returncode
                c.exits.append(code)
                if now - c.started_at >= self._stable:
                    c.backoff = self._backoff[0]
                c.restart_at = now + c.backoff
                self._say(f"reachgate up: {c.name} exited with status {code}; restarting in "
                          f"{c.backoff:.1f} s (log {c.log})")
                c.backoff = min(2 * c.backoff, self._backoff[1])
                c.proc = None
            if c.proc is None and c.restart_at is not None and now >= c.restart_at:
                try:
                    self._start(c)
                except Exception as exc:  # e.g. the port is still taken: try again later
                    c.restart_at = now + c.backoff
                    self._say(f"reachgate up: could not restart {c.name} ({exc}); next try in {c.backoff:.1f} s")
                    continue
                c.restarts += 1
                self._say(f"reachgate up: {c.name} restarted (pid {c.proc.pid if c.proc else '?'}, "
                          f"restart {c.restarts})")

    def stop(self, timeout: float = 5.0) -> None:
        """SIGTERM in stop order (agents, services, broker), each rank waited for in turn."""
        for rank in sorted({c.stop_rank for c in self.children}):
            stop_processes([c.proc for c in self.children if c.stop_rank == rank and c.proc is not None], timeout)
        for c in self.children:
            c.restart_at = None


def stop_processes(procs: list[subprocess.Popen[bytes]], timeout: float = 5.0) -> None:
    """SIGTERM every process, wait up to `timeout` in all, then SIGKILL what is left."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(max(0.0, deadline - time.monotonic()))
        if p.poll() is None:
            p.kill()
            p.wait()


def _say(line: str) -> None:
    # A closed terminal or pipe must not stop the supervision of robots.
    with contextlib.suppress(OSError):
        print(line, flush=True)
