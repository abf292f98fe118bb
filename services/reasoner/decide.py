"""Reasoner output validation, pure: raw model output → the proposal's vocabulary.

Anything outside the vocabulary of paper eq. 7 is refused; the service then proposes
HOLD explicitly, so a confused model can only make the team more conservative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import orjson

from contracts import Action


@dataclass(frozen=True)
class ParsedProposal:
    action: Action
    per_robot: dict[str, Action]
    rationale: str
    view_targets: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class Refusal:
    reason: str
    detail: str


def parse_proposal(raw: str | bytes | dict[str, Any], robots: list[str]) -> ParsedProposal | Refusal:
    if isinstance(raw, str | bytes):
        try:
            raw = orjson.loads(raw)
        except orjson.JSONDecodeError as exc:
            return Refusal("malformed_json", str(exc)[:200])
    if not isinstance(raw, dict) or "action" not in raw:
        return Refusal("schema_invalid", "expected an object with an 'action' field")
    per_robot_raw = raw.get("per_robot") or {}
    if not isinstance(per_robot_raw, dict):
        # (A list or a string here raised AttributeError, which ended the service's loop
        # and left the previous proposal in force, red-team finding.)
        return Refusal("schema_invalid", f"per_robot must map robot ids to actions, got {type(per_robot_raw).__name__}")
    try:
        action = Action(str(raw["action"]).upper())
        per_robot = {str(k): Action(str(v).upper()) for k, v in per_robot_raw.items()}
    except ValueError as exc:
        return Refusal("unknown_action", f"{exc}; expected one of {[a.value for a in Action]}")
    unknown = sorted(set(per_robot) - set(robots))
    if unknown:
        return Refusal("unknown_robot", f"per_robot names unknown robots {unknown}")
    views = _view_targets(raw.get("view_targets"), robots)
    if isinstance(views, Refusal):
        return views
    return ParsedProposal(action, per_robot, str(raw.get("rationale", ""))[:400], views)


def _view_targets(raw: Any, robots: list[str]) -> dict[str, tuple[float, float]] | Refusal:
    """{robot: [x, y]} of finite world points, for known robots only."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        return Refusal("schema_invalid", "view_targets must map robot ids to [x, y]")
    out: dict[str, tuple[float, float]] = {}
    for rid, point in raw.items():
        if str(rid) not in robots:
            return Refusal("unknown_robot", f"view_targets names unknown robot {rid!r}")
        try:
            x, y = (float(v) for v in point)
        except (TypeError, ValueError):
            return Refusal("schema_invalid", f"view_targets[{rid!r}] must be [x, y], got {point!r}")
        if not (math.isfinite(x) and math.isfinite(y)):
            return Refusal("schema_invalid", f"view_targets[{rid!r}] must be finite, got {point!r}")
        out[str(rid)] = (x, y)
    return out
