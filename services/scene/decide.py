"""Gate 2 decisions, pure: validate a model's raw output against the scene schema and
against the frame it claims to describe. Invalid, partial or inconsistent output is
refused with a reason; it never reaches geometry.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import orjson
from pydantic import ValidationError

from contracts import FrameRef, VlmScene


@dataclass(frozen=True)
class Refusal:
    reason: str
    detail: str


def validate_scene(raw: str | bytes | dict[str, Any], frame: FrameRef, *, border_px: float = 4.0) -> VlmScene | Refusal:
    if isinstance(raw, str | bytes):
        try:
            raw = orjson.loads(raw)
        except orjson.JSONDecodeError as exc:
            return Refusal("malformed_json", str(exc)[:200])
    if not isinstance(raw, dict):
        return Refusal("schema_invalid", f"expected a JSON object, got {type(raw).__name__}")
    try:
        scene = VlmScene.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        return Refusal("schema_invalid", f"{exc.error_count()} error(s); first at {loc or '<root>'}: {first['msg']}")
    lo_u, lo_v, hi_u, hi_v = -border_px, -border_px, frame.width + border_px, frame.height + border_px

    def outside(u: float, v: float) -> bool:
        return not (lo_u <= u <= hi_u and lo_v <= v <= hi_v)

    for i, obj in enumerate(scene.objects):
        u0, v0, u1, v1 = obj.box
        if outside(u0, v0) or outside(u1, v1):
            return Refusal("inconsistent_scene", f"objects.{i} ({obj.label}) box {obj.box} outside the "
                                                 f"{frame.width}x{frame.height} frame")
    for name, regions in (("floor", scene.floor), ("hazards", scene.hazards)):
        for i, region in enumerate(regions):
            if any(outside(u, v) for u, v in region.polygon):
                return Refusal("inconsistent_scene", f"{name}.{i} polygon leaves the frame")
    if scene.goal is not None:
        u0, v0, u1, v1 = scene.goal.box
        if outside(u0, v0) or outside(u1, v1):
            return Refusal("inconsistent_scene", f"goal box {scene.goal.box} outside the frame")
    return scene
