"""Robot-side command guard (paper eq. 15) and watchdog, pure: `now` is an argument.

A command moves the robot only if, on receipt, 0 ≤ t_now − t_k ≤ T_valid, σ = SAFE, it
is addressed to this robot, and its seq is newer than the last applied one (a restarted
command service is recognised once the last applied command has expired). Any non-SAFE
packet stops the robot at once, whatever its age: stopping is always allowed. The
watchdog stops the robot when the applied command expires, so the robot is at zero
velocity within T_valid of the last fresh SAFE command, whatever happened upstream.
"""

from __future__ import annotations

from dataclasses import dataclass

from contracts import CommandPacket, Sigma


@dataclass(frozen=True)
class Outcome:
    v: float
    omega: float
    reason: str
    accepted: bool

    @property
    def moving(self) -> bool:
        return self.v != 0.0 or self.omega != 0.0


STOPPED = "zero_velocity"


@dataclass
class CommandGuard:
    robot_id: str
    active: CommandPacket | None = None
    last_seq: int = -1
    last_t_k: float = float("-inf")
    last_reason: str = "no_command"

    def on_packet(self, pkt: CommandPacket, now: float) -> Outcome:
        if pkt.robot_id != self.robot_id:
            return self._refuse("wrong_robot", now)
        if pkt.sigma is not Sigma.SAFE:
            self.active = None
            self._note(pkt)
            return self._stop(f"directive:{pkt.d.value}:{pkt.reason}")
        age = now - pkt.t_k
        if age < 0.0:
            return self._refuse("future_command", now)
        if age > pkt.T_valid:
            return self._refuse("stale_command", now)
        if pkt.seq <= self.last_seq and not self._expired(now):
            return self._refuse("old_seq", now)
        self.active = pkt
        self._note(pkt)
        self.last_reason = "command"
        return Outcome(pkt.u_safe.v, pkt.u_safe.omega, "command", True)

    def on_tick(self, now: float) -> Outcome:
        """Watchdog: what the robot should be doing now."""
        if self.active is None:
            return Outcome(0.0, 0.0, self.last_reason, False)
        if self._expired(now):
            self.active = None
            return self._stop("command_expired")
        return Outcome(self.active.u_safe.v, self.active.u_safe.omega, "command", False)

    def _expired(self, now: float) -> bool:
        a = self.active
        return a is None or now - a.t_k > a.T_valid

    def _note(self, pkt: CommandPacket) -> None:
        self.last_seq = pkt.seq
        self.last_t_k = pkt.t_k

    def _stop(self, reason: str) -> Outcome:
        self.last_reason = reason
        return Outcome(0.0, 0.0, reason, True)

    def _refuse(self, reason: str, now: float) -> Outcome:
        # A refused packet changes nothing: the robot keeps the still-valid command or
        # stays stopped; the watchdog stops it when that command expires.
        cur = self.on_tick(now)
        return Outcome(cur.v, cur.omega, reason, False)
