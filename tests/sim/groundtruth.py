"""Ground-truth image boxes for the interpreter tests, computed from the world and the
camera model (independently of both the renderer's rasteriser and the interpreter)."""

from __future__ import annotations

import math

import numpy as np

from shared.geometry.camera import CameraModel
from shared.sim.world import World, box_footprint


def projected_box(model: CameraModel, pose: tuple[float, float, float], points: np.ndarray) -> tuple[float, float, float, float] | None:
    """Axis-aligned image box of world points (all in front of the camera), clipped."""
    uv, depth = model.world_to_pixels(points, pose)
    if (depth <= 0.05).any():
        return None
    c = model.calibration
    u0, v0 = np.clip(uv.min(axis=0), 0, [c.width, c.height])
    u1, v1 = np.clip(uv.max(axis=0), 0, [c.width, c.height])
    if u1 - u0 < 1 or v1 - v0 < 1:
        return None
    return (float(u0), float(v0), float(u1), float(v1))


def prism_points(ring: list[tuple[float, float]], height: float) -> np.ndarray:
    return np.array([[x, y, z] for x, y in ring for z in (0.0, height)])


def object_boxes(world: World, model: CameraModel, pose: tuple[float, float, float]) -> dict[str, tuple[str, tuple[float, float, float, float]]]:
    """name → (label, projected box) for furniture and present pedestrians in view."""
    out: dict[str, tuple[str, tuple[float, float, float, float]]] = {}
    for o in world.scenario.objects:
        ring = list(box_footprint(o.center, o.size, o.yaw).exterior.coords)[:-1]
        b = projected_box(model, pose, prism_points(ring, o.height))
        if b is not None:
            out[o.name] = (o.kind, b)
    for p in world.pedestrians():
        if p.present:
            ring = [(p.x + p.radius * math.cos(a), p.y + p.radius * math.sin(a))
                    for a in np.linspace(0, 2 * math.pi, 10, endpoint=False)]
            b = projected_box(model, pose, prism_points(ring, p.height))
            if b is not None:
                out[p.name] = ("person", b)
    return out


def iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
