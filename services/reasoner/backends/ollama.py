"""Reasoner backend on a language model served by Ollama (qwen3, non-thinking).

The model sees a compact JSON digest of the structured context C_k (paper eq. 7) built
by `build_context_json`, and must answer {"action", "per_robot", "rationale"}; decoding
is constrained by a JSON schema whose `per_robot` keys are exactly this cycle's robots
and whose values are the Action vocabulary. Thinking is off (`think=False`): the cycle
cannot wait for a reasoning trace, and the proposal is advisory anyway.

This module returns the model's raw text; the reasoner service validates it. It has no
command authority and never pulls models. It talks to Ollama through
`shared.ollama.OllamaChat` (the one Ollama client, shared with the scene backend); errors
are that client's `BackendError`s.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from contracts import Action, GeometricScene, Polygon
from services.reasoner.backends.base import ReasonerContext
from services.reasoner.backends.rules import robot_ways
from services.reasoner.precedence import Conflict, PrecedenceBook, PrecedenceSettings
from shared.backend import ModelReply
from shared.ollama import OllamaBackend, OllamaOptions

__all__ = [
    "MAX_OBSTACLES",
    "OllamaReasonerBackend",
    "REASONER_SYSTEM_PROMPT",
    "build_context_json",
    "proposal_schema",
]

#: Nearest obstacles (and hazards) given to the model; the rest are counted, not listed.
MAX_OBSTACLES = 12

REASONER_SYSTEM_PROMPT = """\
You advise a team of ground robots. A separate reachability safety gate checks every \
motion before it happens, so you only propose a symbolic action; you cannot command motion.

You receive one JSON object (units: metres, radians, seconds, world frame):
- "robots": per robot id: "pose" [x, y, theta], "v" (m/s), "omega" (rad/s), "mode", \
"goal" [x, y] or null, "goal_dist", "has_path" (whether a candidate path exists for \
this robot: to the goal, or, when only perceived furniture far ahead closes the way, as \
near the goal as is free), "has_corridor".
- "obstacles": nearest first: "id", "label", "dynamic", "centroid" [x, y], "dist" per \
robot (distance from the robot centre to the obstacle's footprint; 0 means overlapping), \
"r_safe" per robot (required clearance), "conf" (null = unknown).
- "hazards": non-traversable regions (stairs, drops) with "centroid" and "dist" per robot.
- "conflicts": pairs of robots whose ways meet where they cannot both pass: "first" goes first, "yields" gives way (decided by the team's precedence rule).
- "scene_age_s": how old the perception is; "omitted": obstacles not listed.

Actions:
- PROCEED: the path to the goal is clear (every dist comfortably above r_safe).
- AVOID_AND_PROCEED: an obstacle is near the path but a candidate path exists around it.
- YIELD: the robot gives way to another robot it is in conflict with (it is "yields" in "conflicts", or it stands at its goal in another robot's way): it waits clear of the other robot's way or backs off; the gate verifies every such motion. The robot that goes first gets AVOID_AND_PROCEED to pass around it.
- REPLAN: no candidate path for the robot, or its goal is blocked or inside a hazard.
- HOLD: the situation is unclear (stale scene, uncertain detections, a person moving \
nearby whose intent is unclear): wait.
- STOP: a person or obstacle is within r_safe of a robot, or a robot is heading into a hazard.

Answer with one JSON object and nothing else: {"action": the action for the team, \
"per_robot": {robot id: action for that robot, for every robot}, "rationale": one short \
sentence}. The team action must be the most restrictive of the per-robot actions \
(STOP > HOLD > REPLAN > YIELD > AVOID_AND_PROCEED > PROCEED).
"""


def proposal_schema(robot_ids: Sequence[str]) -> dict[str, Any]:
    """JSON schema of the model's answer for these robots (Ollama `format`)."""
    action = {"type": "string", "enum": [a.value for a in Action]}
    ids = sorted(robot_ids)
    return {
        "type": "object",
        "properties": {
            "action": action,
            "per_robot": {
                "type": "object",
                "properties": {rid: action for rid in ids},
                "required": ids,
                "additionalProperties": False,
            },
            "rationale": {"type": "string", "maxLength": 400},
        },
        "required": ["action", "per_robot", "rationale"],
        "additionalProperties": False,
    }


def _r(x: float, nd: int = 2) -> float:
    # Rounding keeps the prompt short; centimetres are far below the model's resolution.
    return round(float(x), nd) + 0.0  # + 0.0 turns -0.0 into 0.0


def _centroid(ring: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """Area centroid of a simple polygon (vertex mean when degenerate)."""
    a = cx = cy = 0.0
    n = len(ring)
    for i in range(n):
        x0, y0 = ring[i]
        x1, y1 = ring[(i + 1) % n]
        cross = x0 * y1 - x1 * y0
        a += cross
        cx += (x0 + x1) * cross
        cy += (y0 + y1) * cross
    if abs(a) < 1e-12:
        return (sum(p[0] for p in ring) / n, sum(p[1] for p in ring) / n)
    return (cx / (3.0 * a), cy / (3.0 * a))


def _inside(p: tuple[float, float], ring: Sequence[tuple[float, float]]) -> bool:
    x, y = p
    inside = False
    n = len(ring)
    for i in range(n):
        x0, y0 = ring[i]
        x1, y1 = ring[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _seg_dist(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / L2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def polygon_distance(p: tuple[float, float], poly: Polygon) -> float:
    """Distance from point p to the polygon's area (0 inside; holes count as outside)."""
    ext = poly.exterior
    d_ext = min(_seg_dist(p, ext[i], ext[(i + 1) % len(ext)]) for i in range(len(ext)))
    if not _inside(p, ext):
        return d_ext
    for hole in poly.holes:
        if _inside(p, hole):
            return min(_seg_dist(p, hole[i], hole[(i + 1) % len(hole)]) for i in range(len(hole)))
    return 0.0


def _context_now(context: ReasonerContext) -> float:
    stamps = [s.stamp for r in context.robots.values() for s in r.streams]
    return max(stamps) if stamps else context.scene.observed_at


def build_context_json(context: ReasonerContext, now: float | None = None,
                       conflicts: Sequence[Conflict] = ()) -> dict[str, Any]:
    """Compact, deterministic digest of C_k for the prompt (`conflicts`: the team's
    precedence between robots whose ways meet, services/reasoner/precedence.py).

    `now` defaults to the newest robot stream stamp in the context (the data's own
    clock, so simulated runs and replays give identical prompts). Obstacles and hazards
    are sorted by their distance to the nearest robot and cut at MAX_OBSTACLES.
    """
    scene: GeometricScene = context.scene
    t_now = _context_now(context) if now is None else now
    robot_ids = sorted(context.robots)
    positions = {rid: (context.robots[rid].pose.x, context.robots[rid].pose.y) for rid in robot_ids}

    robots: dict[str, Any] = {}
    for rid in robot_ids:
        st = context.robots[rid]
        goal = context.goals.get(rid)
        rc = scene.robots.get(rid)
        robots[rid] = {
            "pose": [_r(st.pose.x), _r(st.pose.y), _r(st.pose.theta)],
            "v": _r(st.v),
            "omega": _r(st.omega),
            "mode": st.mode,
            "goal": [_r(goal[0]), _r(goal[1])] if goal is not None else None,
            "goal_dist": (
                _r(math.hypot(goal[0] - st.pose.x, goal[1] - st.pose.y))
                if goal is not None
                else None
            ),
            "has_path": bool(rc is not None and len(rc.candidate_path) >= 2),
            "has_corridor": bool(rc is not None and rc.corridor),
        }

    obstacles: list[tuple[float, dict[str, Any]]] = []
    for ob in scene.obstacles:
        dist = {rid: polygon_distance(positions[rid], ob.footprint) for rid in robot_ids}
        r_safe = {
            rid: _r(scene.robots[rid].terms[ob.obstacle_id].r_safe)
            for rid in robot_ids
            if rid in scene.robots and ob.obstacle_id in scene.robots[rid].terms
        }
        entry = {
            "id": ob.obstacle_id,
            "label": ob.label,
            "dynamic": ob.dynamic,
            "centroid": [_r(c) for c in _centroid(ob.footprint.exterior)],
            "dist": {rid: _r(d) for rid, d in dist.items()},
            "r_safe": r_safe,
            "conf": _r(ob.confidence) if ob.confidence is not None else None,
        }
        obstacles.append((min(dist.values(), default=math.inf), entry))
    obstacles.sort(key=lambda e: (e[0], e[1]["id"]))

    hazards: list[tuple[float, dict[str, Any]]] = []
    for i, hz in enumerate(scene.hazards):
        dist = {rid: polygon_distance(positions[rid], hz) for rid in robot_ids}
        entry = {
            "id": f"hazard_{i}",
            "centroid": [_r(c) for c in _centroid(hz.exterior)],
            "dist": {rid: _r(d) for rid, d in dist.items()},
        }
        hazards.append((min(dist.values(), default=math.inf), entry))
    hazards.sort(key=lambda e: (e[0], e[1]["id"]))

    return {
        "scene_cycle": scene.cycle_id,
        "scene_age_s": _r(max(0.0, t_now - scene.observed_at)),
        "robots": robots,
        "obstacles": [e for _, e in obstacles[:MAX_OBSTACLES]],
        "hazards": [e for _, e in hazards[:MAX_OBSTACLES]],
        "goal_region": (
            [_r(scene.goal.point[0]), _r(scene.goal.point[1])] if scene.goal is not None else None
        ),
        "omitted": max(0, len(obstacles) - MAX_OBSTACLES) + max(0, len(hazards) - MAX_OBSTACLES),
        "conflicts": [{"first": c.first, "yields": c.yields} for c in conflicts],
    }


class OllamaReasonerBackend(OllamaBackend):
    """A `ReasonerBackend` on an Ollama-served LLM, non-thinking, temperature 0."""

    name = "ollama"

    def __init__(
        self,
        host: str,
        model: str = "qwen3:8b",
        timeout_s: float = 1.0,
        *,
        temperature: float = 0.0,
        options: OllamaOptions | None = None,
        radii: Mapping[str, float] | None = None,
        precedence: PrecedenceSettings | None = None,
        turns_in_place: Mapping[str, bool] | None = None,
        conflict_lookahead_m: float = 3.0,
        goal_tolerance_m: float = 0.35,
    ) -> None:
        opts = options if options is not None else OllamaOptions(temperature=temperature, num_predict=256, num_ctx=4096)
        super().__init__(host, model, timeout_s, opts)
        # The same precedence the rule reasoner applies, told to the model (advisory).
        self.radii = dict(radii or {})
        self.turns_in_place = dict(turns_in_place or {})
        self.book = PrecedenceBook(precedence or PrecedenceSettings())
        self.conflict_lookahead_m = conflict_lookahead_m
        self.goal_tolerance_m = goal_tolerance_m


    async def propose(self, context: ReasonerContext) -> ModelReply:
        ways = robot_ways(context, self.radii, lookahead_m=self.conflict_lookahead_m,
                          goal_tolerance_m=self.goal_tolerance_m, turns_in_place=self.turns_in_place)
        digest = build_context_json(context, conflicts=self.book.update(ways))
        messages = [
            {"role": "system", "content": REASONER_SYSTEM_PROMPT},
            {"role": "user", "content": json.dumps(digest, separators=(",", ":"), sort_keys=True)},
        ]
        return await self._chat.chat(
            messages,
            format=proposal_schema(list(context.robots)),
            think=False,
        )
