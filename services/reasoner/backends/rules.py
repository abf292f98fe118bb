"""Rule-based reasoner: a deterministic stand-in for the LLM, documented rule by rule.

For each robot, in order (the first rule that applies wins):
1. STOP if the robot's position lies inside any inflated obstacle O⁺ (it is already
   where it must not be; only the gate's STOP/HOLD logic should act).
2. HOLD if the scene gives this robot no corridor, or the robot is within
   `goal_tolerance_m` of its goal (arrived).
3. AVOID_AND_PROCEED if an inflated obstacle or hazard comes within `way_half_width_m`
   of the look-ahead segment from the robot toward its goal (length `lookahead_m`) and
   a candidate path exists.
4. REPLAN if such a conflict exists and no candidate path exists.
5. PROCEED otherwise.
A robot found STOP (rule 1) stays STOP while rule 4 would give it REPLAN (it still
waits; only the label flipped). A robot whose way runs into a team mate held by these
rules short of its goal (or released but not yet moving), with no room in its corridor
to pass it, gets REPLAN: it waits behind it rather than being steered beside it.
Robots whose ways meet (issue 12; services/reasoner/precedence.py decides who goes
first, `clearing` or `fixed`): the robot that gives way gets YIELD instead of PROCEED or
AVOID_AND_PROCEED (the gate then verifies waiting, reverse and sidestep candidates that
keep it clear of the other's way). A robot proposed PROCEED whose way passes within the
conflict margin plus twice `way_half_width_m` of another robot's body that yields or is
parked at its goal (not one driving ahead of it: that one is followed) gets
AVOID_AND_PROCEED, so its wide fan can pass around it; a robot parked at its goal that near a driving robot's way or body yields
too (not when it is as near that robot's goal: neighbouring goals would only swap who
blocks whom). A more restrictive action (REPLAN, HOLD, STOP) is kept.
View requests (liveness of DESIGN rule 7): when a robot's way ahead is unobserved
(`unobserved_ahead` in its constraints; the gate makes it WAIT `unobserved_space`) and
the camera robot's own task allows it — it has arrived at its goal (rule 2) — the camera
robot gets REPLAN with a view target at that point: the gate verifies turns on the spot
toward it, so the camera looks where its team mate needs to go.
The team action is the most restrictive per-robot action (STOP > HOLD > REPLAN > YIELD >
AVOID_AND_PROCEED > PROCEED). Like the LLM, its output only shapes the candidate set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from contracts import Action
from services.reasoner.backends.base import ReasonerContext
from services.reasoner.precedence import SAME_WAY_COS, PrecedenceBook, PrecedenceSettings, RobotWay
from shared.geometry.polygons import to_shapely
from shared.geometry.ways import way_ahead

RESTRICTIVENESS = [Action.PROCEED, Action.AVOID_AND_PROCEED, Action.YIELD, Action.REPLAN, Action.HOLD, Action.STOP]
#: Actions under which a robot stays where it is (`_wait_behind_held`).
HELD_ACTIONS = (Action.REPLAN, Action.HOLD, Action.STOP)
#: A robot measured no faster than this (m/s, rad/s) stands (`_wait_behind_held`).
STANDING_MPS = 0.05
STANDING_RADPS = 0.1

#: Footprint radius (m) assumed for a robot the reasoner was not told about: large, so
#: such a robot is in conflict sooner, never later.
UNKNOWN_RADIUS_M = 0.5


class RuleReasoner:
    name = "rules"

    def __init__(self, *, lookahead_m: float = 2.0, goal_tolerance_m: float = 0.35, way_half_width_m: float = 0.15,
                 radii: Mapping[str, float] | None = None, precedence: PrecedenceSettings | None = None,
                 conflict_lookahead_m: float = 3.0, turns_in_place: Mapping[str, bool] | None = None) -> None:
        self.lookahead_m = lookahead_m
        self.way_half_width_m = way_half_width_m
        self.goal_tolerance_m = goal_tolerance_m
        self.radii = dict(radii or {})
        self.book = PrecedenceBook(precedence or PrecedenceSettings())
        self.conflict_lookahead_m = conflict_lookahead_m
        self.turns_in_place = dict(turns_in_place or {})
        #: Robots proposed STOP since their way was last clear (`_keep_stopped`).
        self._stopped: set[str] = set()
        #: Robots held by the rules short of their goal that have not moved since
        #: (`_wait_behind_held`).
        self._held_standing: set[str] = set()

    async def propose(self, context: ReasonerContext) -> dict[str, Any]:
        per_robot: dict[str, Action] = {}
        why: list[str] = []
        for rid, state in context.robots.items():
            action, reason = self._robot_action(context, rid, state.pose.x, state.pose.y)
            per_robot[rid] = action
            why.append(f"{rid}: {reason}")
        self._keep_stopped(per_robot, why)
        self._wait_behind_held(context, per_robot, why)
        self._precedence(context, per_robot, why)
        views = self._view_requests(context, per_robot, why)
        team = max(per_robot.values(), key=RESTRICTIVENESS.index) if per_robot else Action.HOLD
        out: dict[str, Any] = {"action": team.value, "per_robot": {k: v.value for k, v in per_robot.items()},
                               "rationale": "; ".join(why)[:400]}
        if views:
            out["view_targets"] = {k: list(v) for k, v in views.items()}
        return out

    def _keep_stopped(self, per_robot: dict[str, Action], why: list[str]) -> None:
        """Rule 1 latches over rule 4: a robot stopped inside an O⁺ stays STOP while the
        rules would only swap it to REPLAN (its way still blocked, no path), and is
        released when its way is clear (PROCEED, AVOID_AND_PROCEED) or it holds for
        another reason (HOLD). Both STOP and REPLAN hold it where it is; flipping between
        them as a person's O⁺ grows over and shrinks off the robot only flipped the
        issued label (CAUTION/WAIT, issue 12). Never less restrictive than the rules."""
        for rid, action in per_robot.items():
            if action is Action.STOP:
                self._stopped.add(rid)
            elif rid in self._stopped and action is Action.REPLAN:
                per_robot[rid] = Action.STOP
                why.append(f"{rid}: stays stopped (its way is still blocked)")
            else:
                self._stopped.discard(rid)

    def _wait_behind_held(self, ctx: ReasonerContext, per_robot: dict[str, Action], why: list[str]) -> None:
        """A robot whose way ahead runs into a team mate that the rules hold short of its
        goal (REPLAN, HOLD, STOP: it will not move off that way soon), with no room to pass
        it, waits behind it (REPLAN) until that mate moves again: while the rules hold it,
        and after they release it for as long as it has not been measured moving (the
        gate may still withhold it, near the person it waited for; it is then followed,
        same way, not met head-on, where precedence decides). A mate that was never held
        (all robots standing at the start) does not count.

        No room: across the mate's position, perpendicular to this robot's way, its
        eroded corridor has no point r_i + r_j + `margin_m` (the conflict margin, also the
        gate's pass margin) from the mate's centre. Without this rule the robot was
        proposed PROCEED, the gate's detour steered it beside the mate as far as the tubes
        allowed, and there it stopped: it gained a few decimetres, then stood in the
        mate's way when the mate was released (S3: the SVEA behind the Go2 that waits for
        the pedestrian: approve/withhold four times, then a robot_intersection for the
        Go2). Only the rules' own holds count (not a wait this rule gave), so no two
        robots wait for each other. Only ever more restrictive (REPLAN for PROCEED or
        AVOID_AND_PROCEED)."""
        ways = robot_ways(ctx, self.radii, lookahead_m=self.conflict_lookahead_m,
                          goal_tolerance_m=self.goal_tolerance_m)
        # Mates short of their goal that stay where they are: held by the rules, or
        # released by them but still standing (the gate withholds them, e.g. near a
        # person): they have not moved since the rules held them.
        staying = []
        for w in ways:
            st = ctx.robots[w.robot_id]
            standing = abs(st.v) <= STANDING_MPS and abs(st.omega) <= STANDING_RADPS
            if len(w.way) < 2 or not (per_robot.get(w.robot_id) in HELD_ACTIONS or standing):
                self._held_standing.discard(w.robot_id)
                continue
            if per_robot.get(w.robot_id) in HELD_ACTIONS:
                self._held_standing.add(w.robot_id)
            if w.robot_id in self._held_standing:
                staying.append(w)
        if not staying:
            return
        margin = self.book.cfg.margin_m
        for me in ways:
            if per_robot.get(me.robot_id) not in (Action.PROCEED, Action.AVOID_AND_PROCEED) or len(me.way) < 2:
                continue
            line = LineString(me.way)
            for other in staying:
                if other.robot_id == me.robot_id:
                    continue
                reach = me.radius + other.radius + margin
                if not (line.distance(Point(other.position)) < reach and _in_front(me, other)):
                    continue
                if per_robot.get(other.robot_id) not in HELD_ACTIONS and not _same_way(me, other):
                    continue  # a standing robot met head-on: precedence decides (YIELD)
                if me.corridor is not None and _room_beside(me.corridor, line, other.position, reach):
                    continue
                per_robot[me.robot_id] = Action.REPLAN
                why.append(f"{me.robot_id}: waits behind {other.robot_id} (held, no room to pass)")
                break

    def _precedence(self, ctx: ReasonerContext, per_robot: dict[str, Action], why: list[str]) -> None:
        """YIELD for the robot that gives way, AVOID_AND_PROCEED for the one that passes."""
        ways = robot_ways(ctx, self.radii, lookahead_m=self.conflict_lookahead_m,
                          goal_tolerance_m=self.goal_tolerance_m, turns_in_place=self.turns_in_place)
        by_id = {w.robot_id: w for w in ways}
        for c in self.book.update(ways):
            if per_robot.get(c.yields) in (Action.PROCEED, Action.AVOID_AND_PROCEED):
                per_robot[c.yields] = Action.YIELD
                s = c.clearing_m
                detail = (" (its way is blocked, the other's is free)" if c.one_sided
                          else f" (clearing {s[c.yields]:.1f} m vs {s[c.first]:.1f} m)" if s else " (fixed priority)")
                why.insert(0, f"{c.yields}: yields to {c.first}{detail}")
        self._clear_the_way(ctx, ways, per_robot, why)
        for rid, action in per_robot.items():
            me = by_id.get(rid)
            if action is not Action.PROCEED or me is None or len(me.way) < 2:
                continue
            # Another robot's body (one that yields, or one parked at its goal) near the way:
            # within the conflict margin plus the PROCEED fan's half-width twice over (the
            # two robots' tubes need about that much room side by side): pass it with the
            # wide fan, which can also turn on the spot away from it.
            line = LineString(me.way)
            reach = self.book.cfg.margin_m + 2.0 * self.way_half_width_m
            # Only robots that stand aside for it or stand parked: one driving the same
            # way is followed, not passed.
            near = [o.robot_id for o in ways if o.robot_id != rid
                    and (per_robot.get(o.robot_id) is Action.YIELD or len(o.way) < 2)
                    and line.distance(Point(o.position)) < me.radius + o.radius + reach]
            if near:
                per_robot[rid] = Action.AVOID_AND_PROCEED
                why.append(f"{rid}: passes {', '.join(near)}")

    def _clear_the_way(self, ctx: ReasonerContext, ways: list[RobotWay], per_robot: dict[str, Action],
                       why: list[str]) -> None:
        """A robot parked at its goal yields to a robot still driving whose way (or body)
        it stands near, unless it stands near that robot's goal too (their goals are
        neighbours: moving off would only swap who blocks whom)."""
        for me in ways:
            if len(me.way) >= 2 or per_robot.get(me.robot_id) is not Action.HOLD or not self._arrived(ctx, me.robot_id):
                continue
            here = Point(me.position)
            for other in ways:
                if other.robot_id == me.robot_id or len(other.way) < 2:
                    continue
                reach = me.radius + other.radius + self.book.cfg.margin_m + 2.0 * self.way_half_width_m
                goal = ctx.goals.get(other.robot_id)
                near_goal = goal is not None and here.distance(Point(goal)) < reach
                if not near_goal and (LineString(other.way).distance(here) < reach
                                      or here.distance(Point(other.position)) < reach):
                    per_robot[me.robot_id] = Action.YIELD
                    why.insert(0, f"{me.robot_id}: at goal, clears the way for {other.robot_id}")
                    break

    def _view_requests(self, ctx: ReasonerContext, per_robot: dict[str, Action], why: list[str]) -> dict[str, tuple[float, float]]:
        """Ask an idle camera robot to look at the nearest team mate's unobserved way."""
        cameras = {rid for rid, st in ctx.robots.items() if any(s.stream == "camera" for s in st.streams)}
        if ctx.scene.frame is not None:
            cameras.add(ctx.scene.frame.robot_id)
        views: dict[str, tuple[float, float]] = {}
        for cam in sorted(cameras):
            if per_robot.get(cam) is not Action.HOLD or not self._arrived(ctx, cam):
                continue  # its own task does not allow it (still driving, or stopped)
            wanted = [(rid, rc.unobserved_ahead) for rid, rc in sorted(ctx.scene.robots.items())
                      if rid != cam and rc.unobserved_ahead is not None]
            if not wanted:
                continue
            here = ctx.robots[cam].pose
            rid, point = min(wanted, key=lambda w: math.hypot(w[1][0] - here.x, w[1][1] - here.y))
            assert point is not None
            views[cam] = (float(point[0]), float(point[1]))
            per_robot[cam] = Action.REPLAN
            why.append(f"{cam}: view request toward {rid}'s unobserved way")
        return views

    def _arrived(self, ctx: ReasonerContext, rid: str) -> bool:
        goal = ctx.goals.get(rid)
        if goal is None:
            return True
        pose = ctx.robots[rid].pose
        return math.hypot(goal[0] - pose.x, goal[1] - pose.y) <= self.goal_tolerance_m

    def _robot_action(self, ctx: ReasonerContext, rid: str, x: float, y: float) -> tuple[Action, str]:
        constraints = ctx.scene.robots.get(rid)
        here = Point(x, y)
        if constraints is None or constraints.corridor is None:
            return Action.HOLD, "no corridor"
        inflated = [to_shapely(p) for p in constraints.inflated.values()]
        if any(p.contains(here) for p in inflated):
            return Action.STOP, "inside an inflated obstacle"
        goal = ctx.goals.get(rid)
        if goal is None:
            return Action.HOLD, "no goal"
        dist = math.hypot(goal[0] - x, goal[1] - y)
        if dist <= self.goal_tolerance_m:
            return Action.HOLD, "at goal"
        reach = min(self.lookahead_m, dist)
        ahead = LineString([(x, y), (x + (goal[0] - x) / dist * reach, y + (goal[1] - y) / dist * reach)])
        # The way is a tube, not a line: an O⁺ within `way_half_width_m` of the centre line
        # already meets the narrow PROCEED fan, so it counts as a conflict.
        way = ahead.buffer(self.way_half_width_m, quad_segs=2) if self.way_half_width_m > 0 else ahead
        blocked = [p for p in inflated + [to_shapely(h) for h in ctx.scene.hazards] if p.intersects(way)]
        if not blocked:
            return Action.PROCEED, "clear toward goal"
        if constraints.candidate_path:
            return Action.AVOID_AND_PROCEED, f"{len(blocked)} conflict(s) ahead, path around exists"
        return Action.REPLAN, f"{len(blocked)} conflict(s) ahead, no path"


def robot_ways(ctx: ReasonerContext, radii: Mapping[str, float], *, lookahead_m: float,
               goal_tolerance_m: float, turns_in_place: Mapping[str, bool] | None = None) -> list[RobotWay]:
    """Each robot's way ahead for precedence (sorted by id, so the result is deterministic);
    a robot at its goal, without a goal or without constraints has no way."""
    out = []
    for rid in sorted(ctx.robots):
        pose = ctx.robots[rid].pose
        here = (pose.x, pose.y)
        goal = ctx.goals.get(rid)
        rc = ctx.scene.robots.get(rid)
        way: tuple[tuple[float, float], ...] = ()
        corridor = None
        if rc is not None and goal is not None and math.dist(here, goal) > goal_tolerance_m:
            way = way_ahead(rc.candidate_path, here, goal, lookahead_m)
            if rc.corridor is not None:
                parts = rc.corridor if isinstance(rc.corridor, list) else [rc.corridor]
                corridor = unary_union([to_shapely(p) for p in parts])
        out.append(RobotWay(robot_id=rid, position=here, radius=float(radii.get(rid, UNKNOWN_RADIUS_M)),
                            way=way, corridor=corridor, turns_in_place=bool((turns_in_place or {}).get(rid))))
    return out


def _in_front(me: RobotWay, other: RobotWay) -> bool:
    """Is `other` in front of `me`, along the direction `me`'s way sets off in (0.5 m)?"""
    line = LineString(me.way)
    p = line.interpolate(min(0.5, line.length))
    dx, dy = p.x - me.position[0], p.y - me.position[1]
    return dx * (other.position[0] - me.position[0]) + dy * (other.position[1] - me.position[1]) > 0.0


def _same_way(me: RobotWay, other: RobotWay) -> bool:
    """Do the two ways set off in directions less than 60° apart (following, not
    meeting: `precedence.SAME_WAY_COS`)?"""
    def heading(w: RobotWay) -> tuple[float, float]:
        line = LineString(w.way)
        p = line.interpolate(min(0.5, line.length))
        dx, dy = p.x - w.position[0], p.y - w.position[1]
        n = math.hypot(dx, dy)
        return (dx / n, dy / n) if n > 1e-12 else (0.0, 0.0)

    a, b = heading(me), heading(other)
    return a[0] * b[0] + a[1] * b[1] >= SAME_WAY_COS


def _room_beside(corridor: BaseGeometry, way: LineString, at: tuple[float, float], clear: float) -> bool:
    """Does the corridor (centre space of the robot driving `way`) hold a point `clear`
    or more from `at`, on the cross-section through `at` perpendicular to the way where
    it passes `at`?"""
    s = way.project(Point(at))
    a = way.interpolate(max(0.0, s - 0.05))
    b = way.interpolate(min(way.length, s + 0.05))
    dx, dy = b.x - a.x, b.y - a.y
    n = math.hypot(dx, dy)
    if n < 1e-12:
        return True  # no direction to measure across: do not hold on it
    nx, ny = -dy / n, dx / n
    span = 4.0 * clear
    cut = LineString([(at[0] - span * nx, at[1] - span * ny), (at[0] + span * nx, at[1] + span * ny)])
    free = corridor.intersection(cut).difference(Point(at).buffer(clear, quad_segs=16))
    return not free.is_empty and free.length > 0.05
