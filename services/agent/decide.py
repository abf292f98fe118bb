"""Robot-side command guard (paper eq. 15) and watchdog, pure: the times are arguments.

`now` is the robot's own (wall) clock; `mono` is its monotonic clock, which never steps.
A command moves the robot only if, on receipt:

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

The watchdog stops the robot at the applied command's expiry (t_state + T_valid). The
freshness check on receipt is on the wall clock (the stamps are); how long the command
may still run after receipt is measured on the monotonic clock: on acceptance the
validity left (expiry − now, at most T_valid) becomes a monotonic deadline, and the
command stops at the EARLIER of that deadline and the wall-clock expiry. A wall clock
stepped back while no packet arrives (a lost broker) cannot extend the command (DESIGN
rule 6); one stepped forward stops it early (fail closed).

Every stop (expiry, HOLD, STOP) is the platform's stop manoeuvre: the agent commands zero
at once and the platform decelerates within its configured envelope (shared/reach/stop.py),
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
    #: Expiry of the command in force on the monotonic clock, fixed on its receipt.
    active_until_mono: float | None = None

    @property
    def last_seq(self) -> int:
        return self.last_key[1]

    def on_packet(self, pkt: CommandPacket, now: float, mono: float) -> Outcome:
        """`now`: the robot's wall clock; `mono`: its monotonic clock, read together.
        No default: a caller that has only the wall clock would get a watchdog that a
        clock step back extends."""
        if pkt.robot_id != self.robot_id:
            return self._refuse("wrong_robot", now, mono)
        if finite(pkt.t_k):
            self.last_t_k, self.last_received = pkt.t_k, now
        key = (pkt.epoch, pkt.seq)
        if pkt.sigma is not Sigma.SAFE:
            self.active = None
            self.active_until_mono = None
            if key > self.last_key:
                self.last_key = key
            return self._stop(f"directive:{pkt.d.value}:{pkt.reason}")
        bad = limits_violation(pkt, self.limits)
        if bad is not None:
            return self._refuse(f"outside_limits:{bad}", now, mono)
        if key <= self.last_key:
            return self._refuse("old_epoch" if pkt.epoch < self.last_key[0] else "old_seq", now, mono)
        assert pkt.t_state is not None  # limits_violation refused a missing one
        age = now - pkt.t_state
        if not at_most(0.0, age):
            return self._refuse("future_command", now, mono)
        if not in_range(age, 0.0, pkt.T_valid) or age >= pkt.T_valid:
            return self._refuse("stale_command", now, mono)
        if not finite(mono):
            return self._refuse("clock_unreadable", now, mono)
        self.active = pkt
        # The validity left, expiry − now (≤ T_valid by the age check), from `mono`. Written
        # as the expiry plus the clocks' offset at receipt so that, on a clock whose two
        # readings agree (simulation), it is the expiry to the bit.
        self.active_until_mono = (pkt.t_state + pkt.T_valid) + (mono - now)
        self.following = pkt
        self.last_key = key
        self.last_reason = "command"
        return Outcome(pkt.u_safe.v, pkt.u_safe.omega, "command", True)

    def on_tick(self, now: float, mono: float) -> Outcome:
        """Watchdog: what the robot should be doing now (`now`, `mono` as in `on_packet`)."""
        if self.active is None:
            return Outcome(0.0, 0.0, self.last_reason, False)
        if self._expired(now, mono):
            self.active = None
            self.active_until_mono = None
            return self._stop("command_expired")
        return Outcome(self.active.u_safe.v, self.active.u_safe.omega, "command", False)

    def expiry(self) -> float | None:
        """Robot-clock (wall) time the command in force expires."""
        a = self.active
        if a is None or a.t_state is None:
            return None
        return a.t_state + a.T_valid

    def stop_due(self, now: float, mono: float) -> float | None:
        """Monotonic time the command in force stops, as the clocks read now: the earlier
        of its monotonic deadline and its wall-clock expiry carried over at `now` (the
        watchdog wakes then). None: no command, or a reading that is not finite (the
        watchdog's periodic tick then stops the robot)."""
        end, until = self.expiry(), self.active_until_mono
        if end is None or until is None:
            return None
        due = min(until, end + (mono - now))
        return due if finite(due) else None

    def _expired(self, now: float, mono: float) -> bool:
        end, until = self.expiry(), self.active_until_mono
        # NaN-proof: only finite readings strictly before both deadlines keep the command.
        if end is None or until is None:
            return True
        return not (finite(now) and now < end and finite(mono) and mono < until)

    def _stop(self, reason: str) -> Outcome:
        self.last_reason = reason
        return Outcome(0.0, 0.0, reason, True)

    def _refuse(self, reason: str, now: float, mono: float) -> Outcome:
        # A refused packet changes nothing: the robot keeps the still-valid command or
        # stays stopped; the watchdog stops it when that command expires.
        cur = self.on_tick(now, mono)
        return Outcome(cur.v, cur.omega, reason, False)


#: A wall clock that gains or loses more than this against the monotonic clock between
#: two watchdog ticks, beyond what slewing explains, has been stepped. The watchdog's
#: deadline holds either way; the step starts a new clock epoch (RobotState.clock_epoch),
#: so the reach gate estimates the offset afresh. Small: a step below it goes unnoticed
#: by the gate's estimate (the two clock reads are adjacent; a false alarm only restarts
#: the estimate, holding the robot until the next command echo).
CLOCK_STEP_S = 0.01
#: chrony slews at most 83 ms/s by default (`maxslewrate` 83333 ppm); 0.1 s/s covers it.
MAX_SLEW_RATE = 0.1


def wall_clock_step(before: tuple[float, float], after: tuple[float, float]) -> float | None:
    """How far the wall clock was stepped between two (wall, monotonic) readings
    (negative: back), or None when the two clocks advanced alike (a slew included)."""
    step = (after[0] - before[0]) - (after[1] - before[1])
    bound = CLOCK_STEP_S + MAX_SLEW_RATE * abs(after[1] - before[1])
    return step if not at_most(abs(step), bound) else None
