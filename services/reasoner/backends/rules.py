"""Rule-based reasoner: a deterministic stand-in for the LLM, documented rule by rule.

For each robot, in order (the first rule that applies wins):
1. STOP if the robot's position lies inside any inflated obstacle O⁺ (it is already
   where it must not be; only the gate's STOP/HOLD logic should act).
2. HOLD if the scene gives this robot no corridor, or the robot is within
   `goal_tolerance_m` of its goal (arrived).
3. AVOID_AND_PROCEED if an inflated obstacle or hazard meets the look-ahead segment from
   the robot toward its goal (length `lookahead_m`) and a candidate path exists.
4. REPLAN if such a conflict exists and no candidate path exists.
5. PROCEED otherwise.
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

    def __init__(self, *, lookahead_m: float = 2.0, goal_tolerance_m: float = 0.35) -> None:
        self.lookahead_m = lookahead_m
        self.goal_tolerance_m = goal_tolerance_m

    async def propose(self, context: ReasonerContext) -> dict[str, Any]:
        per_robot: dict[str, Action] = {}
        why: list[str] = []
        for rid, state in context.robots.items():
            action, reason = self._robot_action(context, rid, state.pose.x, state.pose.y)
            per_robot[rid] = action
            why.append(f"{rid}: {reason}")
        team = max(per_robot.values(), key=RESTRICTIVENESS.index) if per_robot else Action.HOLD
        return {"action": team.value, "per_robot": {k: v.value for k, v in per_robot.items()},
                "rationale": "; ".join(why)[:400]}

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
        blocked = [p for p in inflated + [to_shapely(h) for h in ctx.scene.hazards] if p.intersects(ahead)]
        if not blocked:
            return Action.PROCEED, "clear toward goal"
        if constraints.candidate_path:
            return Action.AVOID_AND_PROCEED, f"{len(blocked)} conflict(s) ahead, path around exists"
        return Action.REPLAN, f"{len(blocked)} conflict(s) ahead, no path"
