"""Gate 2 decisions, pure: validate a model's raw output against the scene schema and
against the frame it claims to describe. Invalid, partial or inconsistent output is
refused with a reason; it never reaches geometry.

Refusals (reason → what was wrong):
    malformed_json          not JSON
    schema_invalid          not a VlmScene (missing `objects`, a number sent as text, NaN, …)
    normalised_coordinates  boxes/polygons in 0..1 instead of pixels, or sub-pixel boxes
    inconsistent_scene      a box or polygon outside the frame
and, for the frame itself, before any model sees it:
    undecodable_frame       not a JPEG, or its pixels do not decode
    oversized_frame         larger than the configured resolution (read from the header)
    inconsistent_frame      the JPEG's size is not the size the robot declared
    black_frame             no pixel brighter than the black level
    frozen_frame            the same pixels as the previous frame
Labels outside the vocabulary are not refused: the contract reads them as `unknown`.
"""

from __future__ import annotations

import hashlib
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


# --- the frame itself: refused before any model sees it ------------------------------

#: SOFn markers (baseline, progressive, lossless, arithmetic): they carry the image size.
_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


def jpeg_size(jpeg: bytes) -> tuple[int, int] | Refusal:
    """(width, height) from the JPEG's frame header, without decoding any pixel.

    Read before decoding so that an 8000x8000 frame costs a header scan, not a gigabyte.
    """
    if not jpeg.startswith(b"\xff\xd8"):
        return Refusal("undecodable_frame", "no JPEG SOI marker")
    i, n = 2, len(jpeg)
    while i + 4 <= n:
        if jpeg[i] != 0xFF:
            return Refusal("undecodable_frame", f"expected a marker at byte {i}")
        marker = jpeg[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # EOI / start of scan before any frame header
            break
        length = int.from_bytes(jpeg[i + 2:i + 4], "big")
        if length < 2 or i + 2 + length > n:
            return Refusal("undecodable_frame", f"segment 0x{marker:02X} length {length} out of range")
        if marker in _SOF:
            if length < 7:
                return Refusal("undecodable_frame", "frame header too short")
            h = int.from_bytes(jpeg[i + 5:i + 7], "big")
            w = int.from_bytes(jpeg[i + 7:i + 9], "big")
            if w == 0 or h == 0:
                return Refusal("undecodable_frame", f"frame header says {w}x{h}")
            return w, h
        i += 2 + length
    return Refusal("undecodable_frame", "no frame header (SOF) before the scan data")


def check_frame_header(jpeg: bytes, frame: FrameRef, *, max_width: int, max_height: int) -> Refusal | None:
    """Refuse an oversized frame, or one whose pixels are not the size the robot declared."""
    size = jpeg_size(jpeg)
    if isinstance(size, Refusal):
        return size
    if not jpeg.rstrip(b"\x00").endswith(b"\xff\xd9"):
        # A truncated JPEG still decodes, with the missing rows filled grey: refuse it.
        return Refusal("undecodable_frame", "truncated JPEG: no end-of-image marker")
    w, h = size
    if w > max_width or h > max_height:
        return Refusal("oversized_frame", f"{w}x{h} px exceeds the configured {max_width}x{max_height}")
    if (w, h) != (frame.width, frame.height):
        return Refusal("inconsistent_frame", f"JPEG is {w}x{h} px, the frame says {frame.width}x{frame.height}")
    return None


def check_frame_pixels(pixels: Any, previous_digest: bytes | None, *, black_level: float) -> tuple[Refusal | None, bytes | None]:
    """Refuse an undecodable, black or frozen frame; returns (refusal, digest of the pixels).

    `pixels` is the decoded image (a numpy array) or None when decoding failed. Black: the
    brightest pixel is at most `black_level` (a covered lens, a dead sensor). Frozen: the
    same pixels as the previous frame (a stuck driver re-sending its last image); a real
    camera's sensor noise makes two live frames differ.
    """
    if pixels is None or getattr(pixels, "size", 0) == 0:
        return Refusal("undecodable_frame", "the JPEG does not decode"), None
    digest = hashlib.blake2b(pixels.tobytes(), digest_size=16).digest()
    peak = float(pixels.max())
    if at_most(peak, black_level):
        return Refusal("black_frame", f"brightest pixel {peak:.0f} ≤ black level {black_level:g}"), digest
    if previous_digest is not None and digest == previous_digest:
        return Refusal("frozen_frame", "same pixels as the previous frame"), digest
    return None, digest
