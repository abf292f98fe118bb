"""Goal region G_goal and a geometrically feasible candidate path π (paper eq. 6).

Goal: from a goal cue (an open door or a waypoint marker) the floor point under the
bottom centre of its box, with a disc of configured radius; otherwise the map goal.

Path: a polyline q_0 … q_N from the robot's position to the goal with every vertex,
and every segment, inside the robot's corridor and outside its O⁺ (stronger than eq. 6,
which constrains the vertices only). The straight line is tried first; otherwise
Dijkstra on an 8-connected grid over A = C_safe − ∪O⁺, rasterised with OpenCV and
eroded by two cells (so grid edges stay inside A), then shortcut greedily. Every
segment of the result is checked exactly with shapely before it is returned; a path
that fails the check is not returned. Deterministic. An empty list means no path was
found at this resolution (or the start lies in O⁺). The path is advisory: the reach
gate decides.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
import cv2
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from contracts.pipeline import GoalCue, GoalRegion, Pose
from shared.geometry.camera import CameraModel
from shared.geometry.polygons import polygon_contract, polygons_of
from shared.geometry.projection import ItemRejection, pose_tuple

Point = tuple[float, float]


def disc_region(point: Point, radius: float) -> shapely.Polygon:
    return shapely.Point(point).buffer(radius, quad_segs=4)


def goal_from_cue(
    model: CameraModel, cue: GoalCue, camera_pose: Pose, radius: float
) -> GoalRegion | ItemRejection:
    """Floor point under the cue box's bottom centre, as a disc of `radius`."""
    u0, _, u1, v1 = cue.box
    v = min(v1, model.calibration.height - 0.5)
    pts, ok = model.pixels_to_floor_world(np.array([[0.5 * (u0 + u1), v]]), pose_tuple(camera_pose))
    if not bool(ok[0]):
        return ItemRejection("goal", 0, cue.kind, "above_horizon", "goal cue bottom centre does not meet the floor within range")
    p = (float(pts[0, 0]), float(pts[0, 1]))
    return GoalRegion(point=p, region=polygon_contract(disc_region(p, radius)), source="perception")


def goal_from_map(point: Point, radius: float) -> GoalRegion:
    p = (float(point[0]), float(point[1]))
    return GoalRegion(point=p, region=polygon_contract(disc_region(p, radius)), source="map")


def candidate_path(
    start: Point,
    goal: Point,
    corridor: BaseGeometry,
    inflated: list[BaseGeometry] = (),  # type: ignore[assignment]
    *,
    goal_region: BaseGeometry | None = None,
    resolution: float = 0.15,
    max_cells: int = 12_000,
) -> list[Point]:
    """Polyline from `start` to the goal inside `corridor` and outside every O⁺, or []."""
    if corridor.is_empty:
        return []
    free = _FreeSet(corridor, inflated)
    if not free.point_ok(start):
        return []
    target = _target(goal, free, goal_region)
    if target is None:
        return []
    if free.segment_ok(start, target):
        return [start, target]
    grid = _grid_path(start, target, free, resolution, max_cells)
    if not grid:
        return []
    path = _shortcut(_drop_collinear(grid), free)
    # The grid argument keeps each edge inside the set up to rasterisation; the exact
    # check below is what the contract relies on.
    if all(free.segment_ok(a, b) for a, b in zip(path, path[1:], strict=False)):
        return path
    return []


class _FreeSet:
    """A = corridor − ∪O⁺ without computing the union: exact predicates on its parts."""

    def __init__(self, corridor: BaseGeometry, inflated: list[BaseGeometry]) -> None:
        shapely.prepare(corridor)
        self.corridor = corridor
        self.plus = np.array([g for g in inflated if not g.is_empty], dtype=object)
        if len(self.plus):
            shapely.prepare(self.plus)

    def point_ok(self, p: Point) -> bool:
        pt = shapely.Point(p)
        return bool(self.corridor.covers(pt)) and not (len(self.plus) and shapely.intersects(self.plus, pt).any())

    def segment_ok(self, a: Point, b: Point) -> bool:
        ln = shapely.LineString([a, b]) if a != b else shapely.Point(a)
        return bool(self.corridor.covers(ln)) and not (len(self.plus) and shapely.intersects(self.plus, ln).any())


def _grid_path(start: Point, target: Point, free: _FreeSet, resolution: float, max_cells: int) -> list[Point]:
    minx, miny, maxx, maxy = free.corridor.bounds
    h = max(resolution, math.sqrt((maxx - minx) * (maxy - miny) / max_cells))
    nx = max(1, int(math.ceil((maxx - minx) / h)))
    ny = max(1, int(math.ceil((maxy - miny) / h)))
    shift = 4
    scale = (1 << shift) / h

    def pix(ring: object) -> np.ndarray:
        xy = shapely.get_coordinates(ring)
        return np.round(np.column_stack([xy[:, 0] - minx - 0.5 * h, xy[:, 1] - miny - 0.5 * h]) * scale).astype(np.int32)

    mask = np.zeros((ny, nx), dtype=np.uint8)
    for part in polygons_of(free.corridor):
        cv2.fillPoly(mask, [pix(part.exterior)], 1, lineType=cv2.LINE_8, shift=shift)
        holes = [pix(r) for r in part.interiors]
        if holes:
            cv2.fillPoly(mask, holes, 0, lineType=cv2.LINE_8, shift=shift)
    blocked = [pix(p.exterior) for g in free.plus for p in polygons_of(g)]
    if blocked:
        cv2.fillPoly(mask, blocked, 0, lineType=cv2.LINE_8, shift=shift)
    # Keep cells whose neighbourhood of 2 cells is free: covers the h·√2/2 reach of a
    # grid edge plus rasterisation error.
    mask = cv2.erode(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)), borderValue=0)
    free_cells = mask.astype(bool)
    if not free_cells.any():
        return []
    idx = np.full((ny, nx), -1, dtype=np.int64)
    cells = np.flatnonzero(free_cells.ravel())
    idx.ravel()[cells] = np.arange(len(cells))
    rows, cols, wts = [], [], []
    shifts = (
        ((slice(None), slice(None, -1)), (slice(None), slice(1, None)), h),
        ((slice(None, -1), slice(None)), (slice(1, None), slice(None)), h),
        ((slice(None, -1), slice(None, -1)), (slice(1, None), slice(1, None)), h * math.sqrt(2.0)),
        ((slice(None, -1), slice(1, None)), (slice(1, None), slice(None, -1)), h * math.sqrt(2.0)),
    )
    for sa, sb, length in shifts:
        a, b = idx[sa], idx[sb]
        m = (a >= 0) & (b >= 0)
        rows.append(a[m])
        cols.append(b[m])
        wts.append(np.full(int(m.sum()), length))
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    w = np.concatenate(wts)
    n = len(cells)
    graph = csr_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n))
    cy, cx = np.divmod(cells, nx)
    xs = minx + (cx + 0.5) * h
    ys = miny + (cy + 0.5) * h
    s_node = _attach(start, xs, ys, free)
    g_node = _attach(target, xs, ys, free)
    if s_node is None or g_node is None:
        return []
    dist, pred = dijkstra(graph, directed=False, indices=s_node, return_predecessors=True)
    if not math.isfinite(dist[g_node]):
        return []
    chain = [g_node]
    while chain[-1] != s_node:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    return [start] + [(float(xs[i]), float(ys[i])) for i in chain] + [target]


def _target(goal: Point, free: _FreeSet, goal_region: BaseGeometry | None) -> Point | None:
    gp = shapely.Point(goal)
    if free.point_ok(goal):
        return (float(goal[0]), float(goal[1]))
    if goal_region is None:
        return None
    reach = goal_region.intersection(free.corridor)
    near = [g for g in free.plus if g.intersects(goal_region)]
    if near and not reach.is_empty:
        reach = reach.difference(shapely.unary_union(near))
    if reach.is_empty:
        return None
    # The reachable point of the goal region nearest the goal point, nudged inside.
    p = nearest_points(reach, gp)[0]
    rp = reach.representative_point()
    for t in (0.0, 0.01, 0.05, 0.2, 0.5, 1.0):
        q = (p.x + t * (rp.x - p.x), p.y + t * (rp.y - p.y))
        if free.point_ok(q):
            return q
    return None


def _attach(p: Point, cx: np.ndarray, cy: np.ndarray, free: _FreeSet, tries: int = 16) -> int | None:
    d = np.hypot(cx - p[0], cy - p[1])
    k = min(tries, len(d))
    order = np.argpartition(d, k - 1)[:k] if k < len(d) else np.arange(len(d))
    order = order[np.lexsort((order, d[order]))]
    for i in order:
        if free.segment_ok(p, (float(cx[i]), float(cy[i]))):
            return int(i)
    return None


def _drop_collinear(pts: list[Point]) -> list[Point]:
    out = [pts[0]]
    for i in range(1, len(pts) - 1):
        (x0, y0), (x1, y1), (x2, y2) = out[-1], pts[i], pts[i + 1]
        if abs((x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)) > 1e-12:
            out.append(pts[i])
    out.append(pts[-1])
    return out


def _shortcut(pts: list[Point], free: _FreeSet) -> list[Point]:
    """Greedy string pulling: from each kept vertex jump to the farthest visible one."""
    out = [pts[0]]
    i = 0
    n = len(pts)
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not free.segment_ok(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return out
