r"""Bounds on a robot's clock offset from the server, from its own message stream.

θ = t_robot − t_server (DESIGN rule 9). Two kinds of observation bound it, without
assuming anything about network delays except that they are not negative:

* telemetry: the robot stamps a message at robot time s and the server receives it at
  server time r ≥ s − θ, so θ ≥ s − r (a lower bound);
* command echo: the server sends a packet at server time t_k and the robot receives it
  at robot time a ≥ t_k + θ, so θ ≤ a − t_k (an upper bound; the robot reports a and
  t_k in its RobotState).

The true offset lies in [max lower, min upper]; its width is the sum of the fastest
one-way delays seen in each direction (NTP's bound, without its symmetry assumption).
Clocks drift: with |dθ/dt| ≤ ρ, an observation made at server time t bounds θ(now) only
within ± ρ·(now − t), so every bound is widened by its age and observations older than
the window are dropped. Because the widening is linear in time, the best bound is the
extreme of (bound ± ρ·t), kept in monotone deques (O(1) amortised per observation).
A telemetry bound is aged from its receive time (its send time is unknown); what this
leaves out is ρ times one network delay (1e-4 × 0.1 s = 10 µs), far below the width.

An estimator with no observation of one kind, or whose bounds cross (a robot whose clock
jumped or drifts faster than ρ), has no estimate: the caller holds the robot
(`clock_offset`). Pure: no clock reads, `now` is an argument.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from shared.limits import at_least, finite

__all__ = ["ClockOffsetEstimator", "OffsetBounds"]


@dataclass(frozen=True)
class OffsetBounds:
    """θ ∈ [low, high] (s), θ = t_robot − t_server."""

    low: float
    high: float

    @property
    def error(self) -> float:
        """Width of the interval: how far any point estimate may be from the truth."""
        return self.high - self.low

    @property
    def largest(self) -> float:
        """Largest |θ| the bounds allow."""
        return max(abs(self.low), abs(self.high))

    def to_server(self, t_robot: float) -> tuple[float, float]:
        """Server-clock interval [earliest, latest] of an instant stamped t_robot."""
        return t_robot - self.high, t_robot - self.low


@dataclass
class ClockOffsetEstimator:
    """One robot's offset bounds from its telemetry and its command echoes."""

    window_s: float = 10.0
    drift_bound: float = 1e-4
    # (t_server, bound + ρ·t) for lower bounds, decreasing keys; (t, bound − ρ·t) for
    # upper bounds, increasing keys: the front of each deque is the best bound now.
    _low: deque[tuple[float, float]] = field(default_factory=deque)
    _high: deque[tuple[float, float]] = field(default_factory=deque)
    rejected: int = 0

    def telemetry(self, robot_stamp: float, server_received: float) -> None:
        """The robot stamped a message at `robot_stamp`; it arrived at `server_received`."""
        if not finite(robot_stamp, server_received):
            self.rejected += 1
            return
        key = (robot_stamp - server_received) + self.drift_bound * server_received
        while self._low and self._low[-1][1] <= key:
            self._low.pop()
        self._low.append((server_received, key))

    def echo(self, server_sent: float, robot_received: float, server_now: float) -> None:
        """The robot received at `robot_received` a packet the server sent at `server_sent`."""
        if not finite(server_sent, robot_received, server_now) or not at_least(server_now, server_sent):
            self.rejected += 1
            return
        key = (robot_received - server_sent) - self.drift_bound * server_sent
        while self._high and self._high[-1][1] >= key:
            self._high.pop()
        self._high.append((server_sent, key))

    def bounds(self, now: float) -> OffsetBounds | None:
        """Bounds on θ at server time `now`, or None when there are none (hold)."""
        horizon = now - self.window_s
        for q in (self._low, self._high):
            while q and q[0][0] < horizon:
                q.popleft()
        if not self._low or not self._high:
            return None
        low = self._low[0][1] - self.drift_bound * now
        high = self._high[0][1] + self.drift_bound * now
        if not at_least(high, low):
            return None
        return OffsetBounds(low, high)
