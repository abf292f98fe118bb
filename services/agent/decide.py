"""Robot-side command guard (paper eq. 15) and watchdog, pure: `now` is an argument.

`now` is the robot's own clock. A command moves the robot only if, on receipt:

- it is addressed to this robot and σ = SAFE;
- it is within the platform's limits: finite values, |v| ≤ v_max, |ω| ≤ ω_max and
  0 < T_valid ≤ the configured maximum (`outside_limits:<field>`);
- 0 ≤ t_now − t_state ≤ T_valid, where t_state is this robot's own stamp of the state the
  command was computed from: both sides of eq. 15 are read on this robot's clock, so no
  cross-clock comparison decides motion (DESIGN rule 9);
- its (epoch, seq) is newer than every packet seen so far. A non-SAFE packet stops the
  robot at once whatever its age or order (stopping is always allowed) and raises the
  mark when it is newer, never lowers it: a replay of an older SAFE packet after a stop
  is refused, and a restarted command service is recognised by its newer epoch.

The watchdog stops the robot at the applied command's expiry (t_state + T_valid). Every
stop (expiry, HOLD, STOP) is the platform's stop manoeuvre: the agent commands zero at
once and the platform decelerates within its configured envelope (shared/reach/stop.py),
which the gate verified. Every refusal comparison is NaN-proof (shared/limits.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from contracts import CommandPacket, Sigma
from services.agent.settings import AgentSettings
from shared.limits import at_most, finite, in_range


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


@dataclass(frozen=True)
class PlatformLimits:
    """What the platform may be commanded: |v| ≤ v_max, |ω| ≤ omega_max, T_valid ≤ t_valid_max."""

    v_max: float
    omega_max: float
    t_valid_max: float


def limits_violation(pkt: CommandPacket, limits: PlatformLimits) -> str | None:
    """The first field of a SAFE packet outside the platform's limits, or None."""
    u = pkt.u_safe
    if not finite(u.v) or not at_most(abs(u.v), limits.v_max):
        return "v"
    if not finite(u.omega) or not at_most(abs(u.omega), limits.omega_max):
        return "omega"
    if not in_range(pkt.T_valid, 0.0, limits.t_valid_max) or not pkt.T_valid > 0.0:
        return "T_valid"
    if not finite(pkt.t_state):
        return "t_state"
    return None


@dataclass
class CommandGuard:
    robot_id: str
    limits: PlatformLimits = field(default_factory=lambda: PlatformLimits(1.0, 1.0, AgentSettings().t_valid_max))
    active: CommandPacket | None = None
    #: The last SAFE command applied; kept through the stop manoeuvre that follows it
    #: (the simulated lab checks the stop against that command's verified tube).
    following: CommandPacket | None = None
    #: Newest (epoch, seq) seen: SAFE packets must be newer.
    last_key: tuple[int, int] = (-1, -1)
    last_reason: str = "no_command"
    #: Clock echo for the server's offset estimate: t_k of the last packet received and
    #: when (this robot's clock).
    last_t_k: float | None = None
    last_received: float | None = None

    @property
    def last_seq(self) -> int:
        return self.last_key[1]

    def on_packet(self, pkt: CommandPacket, now: float) -> Outcome:
        if pkt.robot_id != self.robot_id:
            return self._refuse("wrong_robot", now)
        if finite(pkt.t_k):
            self.last_t_k, self.last_received = pkt.t_k, now
        key = (pkt.epoch, pkt.seq)
        if pkt.sigma is not Sigma.SAFE:
            self.active = None
            if key > self.last_key:
                self.last_key = key
            return self._stop(f"directive:{pkt.d.value}:{pkt.reason}")
        bad = limits_violation(pkt, self.limits)
        if bad is not None:
            return self._refuse(f"outside_limits:{bad}", now)
        if key <= self.last_key:
            return self._refuse("old_epoch" if pkt.epoch < self.last_key[0] else "old_seq", now)
        assert pkt.t_state is not None  # limits_violation refused a missing one
        age = now - pkt.t_state
        if not at_most(0.0, age):
            return self._refuse("future_command", now)
        if not in_range(age, 0.0, pkt.T_valid) or age >= pkt.T_valid:
            return self._refuse("stale_command", now)
        self.active = pkt
        self.following = pkt
        self.last_key = key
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

    def expiry(self) -> float | None:
        """Robot-clock time the command in force expires (the watchdog wakes then)."""
        a = self.active
        if a is None or a.t_state is None:
            return None
        return a.t_state + a.T_valid

    def _expired(self, now: float) -> bool:
        end = self.expiry()
        # NaN-proof: only a finite `now` strictly before the expiry keeps the command.
        return end is None or not (finite(now) and now < end)

    def _stop(self, reason: str) -> Outcome:
        self.last_reason = reason
        return Outcome(0.0, 0.0, reason, True)

    def _refuse(self, reason: str, now: float) -> Outcome:
        # A refused packet changes nothing: the robot keeps the still-valid command or
        # stays stopped; the watchdog stops it when that command expires.
        cur = self.on_tick(now)
        return Outcome(cur.v, cur.omega, reason, False)
