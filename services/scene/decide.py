"""Gate 2 decisions, pure: validate a model's raw output against the scene schema and
against the frame it claims to describe. Invalid, partial or inconsistent output is
refused with a reason; it never reaches geometry.

Refusals (reason → what was wrong):
    malformed_json          not JSON
    schema_invalid          not a VlmScene (missing `objects`, a number sent as text, NaN, …)
    normalised_coordinates  boxes/polygons in 0..1 instead of pixels, or sub-pixel boxes
    inconsistent_scene      a box or polygon outside the frame
Labels outside the vocabulary are not refused: the contract reads them as `unknown`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import orjson
from pydantic import ValidationError

from contracts import FrameRef, VlmScene
from shared.limits import at_least, at_most, in_range

#: Every coordinate at most this on a frame at least MIN_FRAME_PX wide and high: the
#: model answered in normalised image coordinates, not pixels.
NORMALISED_MAX = 1.5
MIN_FRAME_PX = 100
#: A box narrower or lower than this many pixels is below any model's resolution.
MIN_BOX_PX = 1.0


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
    normalised = _normalised(scene, frame)
    if normalised is not None:
        return Refusal("normalised_coordinates", normalised)
    lo_u, lo_v, hi_u, hi_v = -border_px, -border_px, frame.width + border_px, frame.height + border_px

    def outside(u: float, v: float) -> bool:
        return not (in_range(u, lo_u, hi_u) and in_range(v, lo_v, hi_v))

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


def _normalised(scene: VlmScene, frame: FrameRef) -> str | None:
    """Why the scene's coordinates look normalised (0..1) rather than pixels, or None.

    A box of a 0..1 answer projects near the top-left corner of the image (above the
    horizon), where geometry could not place it: such a scene must not pass as one
    without obstacles.
    """
    boxes = [("objects", i, o.box) for i, o in enumerate(scene.objects)]
    if scene.goal is not None:
        boxes.append(("goal", 0, scene.goal.box))
    for name, i, (u0, v0, u1, v1) in boxes:
        if not (at_least(u1 - u0, MIN_BOX_PX) and at_least(v1 - v0, MIN_BOX_PX)):
            return f"{name}.{i} box {[u0, v0, u1, v1]} is smaller than one pixel"
    coords = [c for _, _, b in boxes for c in b]
    coords += [c for r in (*scene.floor, *scene.hazards) for p in r.polygon for c in p]
    big_frame = at_least(frame.width, MIN_FRAME_PX) and at_least(frame.height, MIN_FRAME_PX)
    if coords and big_frame and all(at_most(c, NORMALISED_MAX) for c in coords):
        return (f"every coordinate is ≤ {NORMALISED_MAX} on a {frame.width}x{frame.height} frame: "
                "normalised coordinates, expected pixels")
    return None
