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
View requests (liveness of DESIGN rule 7): when a robot's way ahead is unobserved
(`unobserved_ahead` in its constraints; the gate makes it WAIT `unobserved_space`) and
the camera robot's own task allows it — it has arrived at its goal (rule 2) — the camera
robot gets REPLAN with a view target at that point: the gate verifies turns on the spot
toward it, so the camera looks where its team mate needs to go.
The team action is the most restrictive per-robot action (STOP > HOLD > REPLAN >
AVOID_AND_PROCEED > PROCEED). Like the LLM, its output only shapes the candidate set.
"""

from __future__ import annotations

import math
from typing import Any

from shapely.geometry import LineString, Point

from contracts import Action
from services.reasoner.backends.base import ReasonerContext
from shared.geometry.polygons import to_shapely

RESTRICTIVENESS = [Action.PROCEED, Action.AVOID_AND_PROCEED, Action.REPLAN, Action.HOLD, Action.STOP]


class RuleReasoner:
    name = "rules"

    def __init__(self, *, lookahead_m: float = 2.0, goal_tolerance_m: float = 0.35, way_half_width_m: float = 0.15) -> None:
        self.lookahead_m = lookahead_m
        self.way_half_width_m = way_half_width_m
        self.goal_tolerance_m = goal_tolerance_m

    async def propose(self, context: ReasonerContext) -> dict[str, Any]:
        per_robot: dict[str, Action] = {}
        why: list[str] = []
        for rid, state in context.robots.items():
            action, reason = self._robot_action(context, rid, state.pose.x, state.pose.y)
            per_robot[rid] = action
            why.append(f"{rid}: {reason}")
        views = self._view_requests(context, per_robot, why)
        team = max(per_robot.values(), key=RESTRICTIVENESS.index) if per_robot else Action.HOLD
        out: dict[str, Any] = {"action": team.value, "per_robot": {k: v.value for k, v in per_robot.items()},
                               "rationale": "; ".join(why)[:400]}
        if views:
            out["view_targets"] = {k: list(v) for k, v in views.items()}
        return out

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
