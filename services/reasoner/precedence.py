"""Precedence between robots whose ways meet (issue 12): who goes first, who yields.

Pure decision code, no I/O. The rule reasoner proposes YIELD for the robot that yields
and the LLM reasoner is told the same precedence in its context; neither has command
authority: the reach gate verifies the yielding robot's back-off and the other robot's
pass with the same predicates as every other motion (η_obs, η_cor, η_int). Precedence
only decides which robot is *asked* to give way, so nothing here can make the gate less
safe; it exists so that two robots that each wait for the other (both WAIT
robot_intersection for ever) do not.

Ways. The way of robot i is its remaining candidate path: from the point of the path
nearest to i, the next `lookahead_m` metres (a straight line to its goal when the scene
gives it no path). Units: metres, world frame.

Conflict. The way of i is blocked by j when it passes within d_ij = r_i + r_j +
`margin_m` of j's position and j is in front of i (along the first `AHEAD_M` of i's way).
Robots i and j (both still driving to a goal) are in conflict when the way of one is
blocked by the other and they do not travel the same way: where the two ways are
nearest, their directions are more than 60° apart (a robot following another waits
behind it; that is no deadlock).

- Head-on (each way blocked by the other): the precedence rule below decides.
- One-sided (only i's way is blocked, j's leads away from i, e.g. once they have passed
  each other and i's goal lies next to where j stands): j goes first whatever the rule,
  since holding j would only keep i blocked; i yields.

Precedence (`rule`):

- ``fixed``: the robot earlier in `priority` goes first (robots missing from it follow,
  in the order given by the caller, i.e. configuration order).
- ``clearing``: the robot closer to clearing the conflict goes first. The conflict
  stretch of i's way is the part within d_ij of j's way; where part of it is narrow (the
  free space across i's way, measured in i's footprint-eroded corridor, has no room for
  j's body beside i's: chord < 2 r_j + `margin_m`), the conflict is that narrow part (the
  doorway, not the rooms on either side). Distance to clear s_i = arc length along i's way
  to the far end of the conflict, plus r_i. Smaller s goes first. A difference below
  `tie_m` is a tie: if exactly one of the two can turn on the spot, that one yields (it
  has the more ways to give way: a car-like robot can only back off along arcs), else
  the fixed order decides.

Latching. Once decided, a head-on pair's precedence holds while the pair stays head-on
under a release distance d_ij + `release_m`: otherwise the yielding robot, backing off,
would soon be "closer to clearing" and the two would swap roles every few cycles. A pair
that becomes one-sided is decided afresh by the one-sided rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry

Rule = Literal["fixed", "clearing"]

#: Ways closer than this in direction (cos 60°) are the same way: following, not meeting.
SAME_WAY_COS = 0.5
#: Spacing (m) of the samples along a way where the corridor's width is measured.
NARROW_STEP_M = 0.1
#: A way's direction of travel: from the robot to the point this far along it (m).
AHEAD_M = 0.5


@dataclass(frozen=True)
class RobotWay:
    """What precedence needs of one robot: where it is, its footprint radius, its way
    ahead (≥ 2 points, or empty when it has arrived or has no goal) and its eroded
    corridor (None: unknown, so no stretch counts as narrow)."""

    robot_id: str
    position: tuple[float, float]
    radius: float
    way: tuple[tuple[float, float], ...]
    corridor: BaseGeometry | None = None
    #: The platform can turn on the spot (no curvature limit).
    turns_in_place: bool = False


@dataclass(frozen=True)
class PrecedenceSettings:
    rule: Rule = "clearing"
    #: Fixed order (first goes first); also the tie-break of `clearing`.
    priority: tuple[str, ...] = ()
    #: Gap (m) beyond the two bodies within which ways count as meeting.
    margin_m: float = 0.5
    #: Extra distance (m) the pair must separate by before a latched precedence is dropped.
    release_m: float = 0.3
    #: Distances to clear closer than this (m) are a tie.
    tie_m: float = 0.2


@dataclass(frozen=True)
class Conflict:
    """One pair in conflict: `first` goes first, `yields` gives way."""

    first: str
    yields: str
    rule: Rule
    #: Distance to clear per robot (m; `clearing` only, else empty).
    clearing_m: Mapping[str, float] = field(default_factory=dict)
    #: Only the yielding robot's way was blocked (the other's leads away from it).
    one_sided: bool = False

    @property
    def pair(self) -> tuple[str, str]:
        a, b = sorted((self.first, self.yields))
        return (a, b)


def _direction(line: LineString, s: float) -> tuple[float, float]:
    a = line.interpolate(max(0.0, s - 0.05))
    b = line.interpolate(min(line.length, s + 0.05))
    dx, dy = b.x - a.x, b.y - a.y
    n = math.hypot(dx, dy)
    return (dx / n, dy / n) if n > 1e-12 else (0.0, 0.0)


def _blocked(a: RobotWay, b: RobotWay, reach: float) -> tuple[bool, bool]:
    """(a's way is blocked by b, b's way is blocked by a): the way comes within `reach` of
    the other robot, which is ahead; (False, False) when they travel the same way."""
    if len(a.way) < 2 or len(b.way) < 2:
        return (False, False)
    la, lb = LineString(a.way), LineString(b.way)
    a_blocked = la.distance(Point(b.position)) < reach and _ahead(a, b)
    b_blocked = lb.distance(Point(a.position)) < reach and _ahead(b, a)
    if not (a_blocked or b_blocked):
        return (False, False)
    # Directions where the ways are nearest each other.
    pa, pb = _nearest(la, lb)
    da, db = _direction(la, la.project(pa)), _direction(lb, lb.project(pb))
    if da[0] * db[0] + da[1] * db[1] >= SAME_WAY_COS:
        return (False, False)
    return (a_blocked, b_blocked)


def _ahead(a: RobotWay, b: RobotWay) -> bool:
    """Is b in front of a, along the direction a's way sets off in?"""
    line = LineString(a.way)
    p = line.interpolate(min(AHEAD_M, line.length))
    dx, dy = p.x - a.position[0], p.y - a.position[1]
    return dx * (b.position[0] - a.position[0]) + dy * (b.position[1] - a.position[1]) > 0.0


def _nearest(la: LineString, lb: LineString) -> tuple[Point, Point]:
    from shapely.ops import nearest_points

    pa, pb = nearest_points(la, lb)
    return pa, pb


def _chord(corridor: BaseGeometry, p: Point, direction: tuple[float, float], span: float) -> float:
    """Length of the corridor's cross-section through p, perpendicular to `direction`
    (the piece containing p; 0 when p is outside the corridor)."""
    nx, ny = -direction[1], direction[0]
    cut = LineString([(p.x - span * nx, p.y - span * ny), (p.x + span * nx, p.y + span * ny)])
    inter = corridor.intersection(cut)
    pieces = getattr(inter, "geoms", [inter])
    for piece in pieces:
        if isinstance(piece, LineString) and not piece.is_empty and piece.distance(p) < 1e-6:
            return float(piece.length)
    return 0.0


def distance_to_clear(a: RobotWay, b: RobotWay, margin_m: float) -> float:
    """s_a: arc length along a's way to the far end of its conflict with b, plus r_a (see
    the module docstring); +∞ when a has no way."""
    if len(a.way) < 2 or len(b.way) < 2:
        return math.inf
    la, lb = LineString(a.way), LineString(b.way)
    reach = a.radius + b.radius + margin_m
    n = max(2, int(math.ceil(la.length / NARROW_STEP_M)) + 1)
    stretch: list[float] = []
    narrow: list[float] = []
    for k in range(n):
        s = la.length * k / (n - 1)
        p = la.interpolate(s)
        if lb.distance(p) >= reach:
            continue
        stretch.append(s)
        if a.corridor is not None and _chord(a.corridor, p, _direction(la, s), 4.0 * reach) < 2.0 * b.radius + margin_m:
            narrow.append(s)
    if not stretch:
        # b is near a's way only through b's position (the loop samples a's way against b's
        # way): the conflict ends where a has passed b.
        return float(la.project(Point(b.position))) + reach + a.radius
    return max(narrow or stretch) + a.radius


def _order(rid: str, priority: Sequence[str], fallback: Sequence[str]) -> tuple[int, int]:
    rank = list(priority).index(rid) if rid in priority else len(priority)
    return (rank, list(fallback).index(rid) if rid in fallback else len(fallback))


def decide_pair(a: RobotWay, b: RobotWay, cfg: PrecedenceSettings, order: Sequence[str]) -> Conflict:
    """Who of a conflicting pair goes first (no latching)."""
    fixed_first = a if _order(a.robot_id, cfg.priority, order) <= _order(b.robot_id, cfg.priority, order) else b
    if cfg.rule == "fixed":
        other = b if fixed_first is a else a
        return Conflict(first=fixed_first.robot_id, yields=other.robot_id, rule="fixed")
    sa, sb = distance_to_clear(a, b, cfg.margin_m), distance_to_clear(b, a, cfg.margin_m)
    clearing = {a.robot_id: sa, b.robot_id: sb}
    if math.isfinite(sa) and math.isfinite(sb) and abs(sa - sb) < cfg.tie_m:
        if a.turns_in_place != b.turns_in_place:
            first = b if a.turns_in_place else a
        else:
            first = fixed_first
    else:
        first = a if sa < sb else b
    other = b if first is a else a
    return Conflict(first=first.robot_id, yields=other.robot_id, rule="clearing", clearing_m=clearing)


@dataclass
class PrecedenceBook:
    """The latched precedence of every pair in conflict (state of one reasoner)."""

    cfg: PrecedenceSettings = field(default_factory=PrecedenceSettings)
    latched: dict[tuple[str, str], Conflict] = field(default_factory=dict)

    def update(self, robots: Sequence[RobotWay]) -> list[Conflict]:
        """Conflicts now, in a deterministic order; drops pairs that separated."""
        order = [r.robot_id for r in robots]
        out: list[Conflict] = []
        seen: set[tuple[str, str]] = set()
        for i, a in enumerate(robots):
            for b in robots[i + 1:]:
                pair = (min(a.robot_id, b.robot_id), max(a.robot_id, b.robot_id))
                reach = a.radius + b.radius + self.cfg.margin_m
                held = self.latched.get(pair)
                ab, ba = _blocked(a, b, reach + (self.cfg.release_m if held is not None else 0.0))
                if ab and ba:
                    c = held if held is not None and not held.one_sided else decide_pair(a, b, self.cfg, order)
                elif ab or ba:
                    # One-sided: only one robot's way is blocked, by a robot whose own way
                    # leads away. That one goes first whatever the rule: holding it would
                    # only keep the other blocked.
                    free, stuck = (b, a) if ab else (a, b)
                    c = Conflict(first=free.robot_id, yields=stuck.robot_id, rule=self.cfg.rule, one_sided=True)
                else:
                    continue
                self.latched[pair] = c
                out.append(c)
                seen.add(pair)
        for pair in list(self.latched):
            if pair not in seen:
                del self.latched[pair]
        return out


def yielding(conflicts: Sequence[Conflict]) -> dict[str, list[str]]:
    """Robot → the robots it yields to. A robot that goes first in one pair but yields in
    another yields (giving way is never less safe than going)."""
    out: dict[str, list[str]] = {}
    for c in conflicts:
        out.setdefault(c.yields, []).append(c.first)
    return out
