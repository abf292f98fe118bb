"""`PixelSceneInterpreter` ("pixels"): a deterministic stand-in for the VLM.

It reads ONLY the JPEG bytes (cv2.imdecode) and segments the image by colour, so it
works on any camera frame painted with the colour classes of `CLASS_TABLE` — in
practice the simulated lab's frames (shared/sim/render.py paints them). It never
imports or consults simulator ground truth: every number it returns is measured in the
image. Its output is the raw VlmScene-shaped dict; validation stays in the scene gate.

Pipeline per frame (640x480: a few ms):
1. BGR → HSV; one mask per class from the HSV ranges in `CLASS_TABLE`.
2. Morphological cleanup (open removes JPEG / noise speckle and colour fringes at edges,
   close fills small gaps).
3. Object classes → connected components → one SceneObject per component (largest
   first): label, axis-aligned box [u0, v0, u1, v1] (pixel-corner convention: u1 = last
   column + 1), and a confidence justified by segmentation quality (`_confidence`).
4. Floor → outer contours → polygons (cv2.approxPolyDP, ≤ 64 vertices). They are outer
   boundaries: objects and hazards enclosed by floor are NOT cut out (ImageRegion has
   no holes); they are reported as objects / hazards and must be subtracted downstream.
5. Hazard (dark stairwell pattern, closed across its stripes) → polygons.
6. Goal: the largest open-door component → GoalCue(kind="open_door").

Confidence (objects; see `_confidence`): product of a fill term (component area / box
area: solid, unfragmented silhouettes fill their box), solidity (area / convex-hull
area), a truncation factor per image border the box touches (its extent there is
unknown), an occlusion factor (share of the component's outline that borders another
object class: part of it may be hidden) and a size term. It is null — "no resolvable
confidence", treated downstream as maximum perception uncertainty — when the evidence
cannot support a number: components smaller than `MIN_RESOLVED_AREA_PX`, boxes cut by
two or more image borders, fragmented silhouettes (solidity < 0.6), or truncated AND
substantially occluded ones.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from contracts import FrameRef
from services.scene.backends.base import BackendError


@dataclass(frozen=True)
class ColourClass:
    """HSV range of one class, OpenCV units (H 0-179, S and V 0-255), inclusive."""

    h: tuple[int, int]
    s: tuple[int, int]
    v: tuple[int, int]


#: The colour table. Object labels are the keys of `OBJECT_CLASSES`. Ranges are wide in
#: V because faces are shaded (0.7-1.0 of full brightness) and tolerant in H/S for JPEG.
CLASS_TABLE: dict[str, ColourClass] = {
    "floor": ColourClass(h=(95, 116), s=(35, 125), v=(95, 255)),
    "hazard": ColourClass(h=(0, 179), s=(0, 90), v=(0, 75)),
    "door_open": ColourClass(h=(50, 70), s=(120, 255), v=(90, 255)),
    "door_closed": ColourClass(h=(5, 18), s=(110, 255), v=(60, 200)),
    "person": ColourClass(h=(160, 179), s=(120, 255), v=(90, 255)),
    "chair": ColourClass(h=(21, 35), s=(130, 255), v=(100, 255)),
    "cabinet": ColourClass(h=(130, 150), s=(90, 255), v=(70, 255)),
    "table": ColourClass(h=(78, 94), s=(120, 255), v=(70, 255)),
    "box": ColourClass(h=(108, 124), s=(150, 255), v=(70, 255)),
}

#: Colour class → reported object label.
OBJECT_CLASSES: dict[str, str] = {
    "person": "person",
    "chair": "chair",
    "cabinet": "cabinet",
    "table": "table",
    "box": "box",
    "door_closed": "door",
}

#: Components smaller than this are speckle and dropped.
MIN_COMPONENT_AREA_PX = 60
#: Components smaller than this are reported with confidence null.
MIN_RESOLVED_AREA_PX = 400
#: Floor / hazard regions smaller than this fraction of the image are ignored.
MIN_REGION_FRACTION = 0.004
#: A box edge within this many pixels of the image border counts as truncated.
BORDER_PX = 2

_K3 = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
_K5 = cv2.getStructuringElement(cv2.MORPH_RECT, (5, 5))
_K9 = cv2.getStructuringElement(cv2.MORPH_RECT, (9, 9))


class PixelSceneInterpreter:
    """SceneBackend that segments colour-coded frames. Deterministic, no I/O."""

    name = "pixels"

    async def interpret(self, jpeg: bytes, frame: FrameRef) -> dict[str, Any]:
        return self.interpret_sync(jpeg)

    def interpret_sync(self, jpeg: bytes) -> dict[str, Any]:
        img = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            # Never an empty scene (that would read as "nothing here"): the gate refuses.
            raise BackendError("undecodable_frame", "the JPEG does not decode")
        return self.interpret_image(img)

    def interpret_image(self, img: np.ndarray) -> dict[str, Any]:
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        masks = {name: _clean(_mask(hsv, cc), name) for name, cc in CLASS_TABLE.items()}
        h, w = img.shape[:2]

        objects_mask = np.zeros((h, w), dtype=np.uint8)
        for cls in OBJECT_CLASSES:
            objects_mask |= masks[cls]
        objects: list[dict[str, Any]] = []
        for cls, label in OBJECT_CLASSES.items():
            others = objects_mask & ~masks[cls]
            objects += _objects(masks[cls], others, label, w, h)
        objects.sort(key=lambda o: -o["_area"])
        objects = objects[:64]
        for o in objects:
            del o["_area"]

        floor = _regions(masks["floor"], "floor", w, h)
        hazards = _regions(cv2.morphologyEx(masks["hazard"], cv2.MORPH_CLOSE, _K9), "stairwell", w, h)
        goal = _goal(masks["door_open"], w, h)
        return {
            "objects": objects,
            "floor": floor,
            "hazards": hazards,
            "goal": goal,
            "summary": _summary(objects, floor, hazards, goal),
        }


def _mask(hsv: np.ndarray, cc: ColourClass) -> np.ndarray:
    lo = np.array([cc.h[0], cc.s[0], cc.v[0]], dtype=np.uint8)
    hi = np.array([cc.h[1], cc.s[1], cc.v[1]], dtype=np.uint8)
    return cv2.inRange(hsv, lo, hi)


def _clean(mask: np.ndarray, name: str) -> np.ndarray:
    if cv2.countNonZero(mask) < MIN_COMPONENT_AREA_PX:
        return np.zeros_like(mask)
    m = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _K3)
    return cv2.morphologyEx(m, cv2.MORPH_CLOSE, _K5 if name != "floor" else _K9)


def _objects(mask: np.ndarray, others: np.ndarray, label: str, w: int, h: int) -> list[dict[str, Any]]:
    if cv2.countNonZero(mask) < MIN_COMPONENT_AREA_PX:
        return []
    # Label only the class's bounding window (most of the frame is other classes).
    rx, ry, rw, rh = cv2.boundingRect(mask)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask[ry:ry + rh, rx:rx + rw], connectivity=8)
    out = []
    for i in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[i])
        if area < MIN_COMPONENT_AREA_PX:
            continue
        # Work in a 3-pixel padded window around the box (window coordinates first).
        x0, y0 = max(x - 3, 0), max(y - 3, 0)
        x1, y1 = min(x + bw + 3, rw), min(y + bh + 3, rh)
        comp = (lab[y0:y1, x0:x1] == i).astype(np.uint8)
        x, y = x + rx, y + ry
        x0, y0, x1, y1 = x0 + rx, y0 + ry, x1 + rx, y1 + ry
        conf = _confidence(comp, others[y0:y1, x0:x1], (x, y, bw, bh, area), w, h)
        out.append({"label": label, "box": [float(x), float(y), float(x + bw), float(y + bh)],
                    "confidence": conf, "_area": area})
    return out


def _confidence(comp: np.ndarray, others: np.ndarray, stat: tuple[int, int, int, int, int], w: int, h: int) -> float | None:
    x, y, bw, bh, area = stat
    contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull_area = cv2.contourArea(cv2.convexHull(np.concatenate(contours))) if contours else 0.0
    solidity = min(1.0, area / hull_area) if hull_area > 0 else 0.0
    fill = area / float(bw * bh)
    truncated = sum((x <= BORDER_PX, y <= BORDER_PX, x + bw >= w - BORDER_PX, y + bh >= h - BORDER_PX))
    ring = cv2.dilate(comp, _K5) & ~comp & 1
    ring_px = int(ring.sum())
    occlusion = float((ring & (others > 0)).sum()) / ring_px if ring_px else 0.0

    if area < MIN_RESOLVED_AREA_PX or truncated >= 2 or solidity < 0.6 or (truncated and occlusion > 0.3):
        return None
    fill_term = 0.45 + 0.55 * min(1.0, max(0.0, (fill - 0.4) / 0.5))
    size_term = 0.7 + 0.3 * min(1.0, area / 6000.0)
    conf = fill_term * solidity * (0.8**truncated) * (1.0 - 0.6 * occlusion) * size_term
    return round(min(1.0, max(0.0, conf)), 3)


def _polygon(contour: np.ndarray) -> list[tuple[float, float]] | None:
    peri = cv2.arcLength(contour, True)
    eps = max(1.0, 0.004 * peri)
    approx = cv2.approxPolyDP(contour, eps, True)
    while len(approx) > 64:
        eps *= 1.5
        approx = cv2.approxPolyDP(contour, eps, True)
    if len(approx) < 3:
        return None
    return [(float(p[0][0]), float(p[0][1])) for p in approx]


def _regions(mask: np.ndarray, label: str, w: int, h: int) -> list[dict[str, Any]]:
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    min_area = MIN_REGION_FRACTION * w * h
    regions = []
    for c in sorted(contours, key=cv2.contourArea, reverse=True)[:16]:
        a = cv2.contourArea(c)
        if a < min_area:
            break
        poly = _polygon(c)
        if poly is None:
            continue
        # Confidence: how much of the polygon the class actually covers.
        pm = np.zeros((h, w), dtype=np.uint8)
        cv2.fillPoly(pm, [np.round(np.array(poly)).astype(np.int32).reshape(-1, 1, 2)], 1)
        covered = float((mask[pm > 0] > 0).sum()) / max(float(pm.sum()), 1.0)
        regions.append({"label": label, "polygon": poly, "confidence": round(min(1.0, covered), 3)})
    return regions


def _goal(mask: np.ndarray, w: int, h: int) -> dict[str, Any] | None:
    if cv2.countNonZero(mask) < 150:
        return None
    rx, ry, rw, rh = cv2.boundingRect(mask)
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask[ry:ry + rh, rx:rx + rw], connectivity=8)
    if n <= 1:
        return None
    i = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, bw, bh, area = (int(v) for v in stats[i])
    x, y = x + rx, y + ry
    if area < 150:
        return None
    truncated = sum((x <= BORDER_PX, y <= BORDER_PX, x + bw >= w - BORDER_PX, y + bh >= h - BORDER_PX))
    fill = area / float(bw * bh)
    conf: float | None = round(min(1.0, fill) * 0.8**truncated, 3)
    if area < MIN_RESOLVED_AREA_PX or truncated >= 2:
        conf = None
    return {"kind": "open_door", "box": [float(x), float(y), float(x + bw), float(y + bh)], "confidence": conf}


def _summary(objects: list[dict[str, Any]], floor: list[Any], hazards: list[Any], goal: dict[str, Any] | None) -> str:
    counts = Counter(o["label"] for o in objects)
    parts = [", ".join(f"{k}x{v}" for k, v in sorted(counts.items())) or "no objects"]
    parts.append(f"{len(floor)} floor region(s)")
    if hazards:
        parts.append(f"{len(hazards)} hazard region(s) (stairwell)")
    parts.append("open door goal visible" if goal else "no goal cue")
    return "; ".join(parts)
