"""Goal region G_goal and a geometrically feasible candidate path π (paper eq. 6).

Goal: from a goal cue (an open door or a waypoint marker) the floor point under the
bottom centre of its box, with a disc of configured radius; otherwise the map goal.

Path: a polyline q_0 … q_N from the robot's position to the goal with every vertex,
and every segment, inside the robot's corridor and outside its O⁺ (stronger than eq. 6,
which constrains the vertices only). The straight line is tried first; otherwise
Dijkstra (binary heap, `shortest_path.py`) on an 8-connected grid (OpenCV rasterisation of C_safe − ∪O⁺, eroded by one
cell), shared by the robots of one scene (cells free for all of them, one tree grown
from a common target), then greedy shortcutting. Every segment of a result is checked
exactly with shapely against that robot's own sets before it is returned; a robot the
shared search cannot serve gets its own search. Deterministic. An empty list means no
path was found at this resolution (or the start lies in O⁺). `progress_path` is the
fallback the geometry gate uses when perceived furniture alone closes the way: a path
to the reachable free point nearest the goal. Every path is advisory: the reach gate
decides.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from contracts.pipeline import GoalCue, GoalRegion, Pose
from shared.geometry.camera import CameraModel
from shared.geometry.polygons import disc, polygon_contract, polygons_of
from shared.geometry.projection import ItemRejection, pose_tuple
from shared.geometry.shortest_path import dijkstra_tree

Point = tuple[float, float]


def disc_region(point: Point, radius: float) -> shapely.Polygon:
    return disc(float(point[0]), float(point[1]), radius, 4)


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
    return candidate_paths(
        {"_": start}, goal, {"_": (corridor, list(inflated))}, goal_region=goal_region,
        resolution=resolution, max_cells=max_cells,
    )["_"]


def candidate_paths(
    starts: dict[str, Point],
    goal: Point,
    sets: dict[str, tuple[BaseGeometry, list[BaseGeometry]]],
    *,
    goal_region: BaseGeometry | None = None,
    resolution: float = 0.15,
    max_cells: int = 12_000,
) -> dict[str, list[Point]]:
    """`candidate_path` for several robots (sets[rid] = (corridor, O⁺ list)).

    The robots share one grid search: the grid keeps only cells free for every robot,
    one shortest-path tree is grown from a common target, and each robot joins it from
    its own start. Each result is shortcut and checked exactly against that robot's own
    sets; a robot the shared search cannot serve gets its own search.
    """
    frees = {rid: _FreeSet(*sets[rid]) for rid in starts}
    out: dict[str, list[Point]] = {}
    need = [rid for rid in starts if not frees[rid].corridor.is_empty and frees[rid].point_ok(starts[rid])]
    for rid in starts:
        if rid not in need:
            out[rid] = []
    if not need:
        return out

    def alone(rid: str) -> list[Point]:
        return candidate_paths(
            {rid: starts[rid]}, goal, {rid: sets[rid]}, goal_region=goal_region,
            resolution=resolution, max_cells=max_cells,
        )[rid]

    target = _target(goal, [frees[r] for r in need], goal_region, 2.5 * resolution)
    if target is None:
        # No target free for every robot: each robot on its own.
        for rid in need:
            out[rid] = [] if len(need) == 1 else alone(rid)
        return out
    rest = []
    for rid in need:
        if frees[rid].segment_ok(starts[rid], target):
            out[rid] = [starts[rid], target]
        else:
            rest.append(rid)
    rest = [rid for rid in rest if not _set_if(out, rid, _one_waypoint(starts[rid], target, frees[rid]))]
    if not rest:
        return out
    grid = _Grid([frees[r] for r in rest], resolution, max_cells)
    tree = grid.tree_from(target)
    for rid in rest:
        path = grid.path_from(starts[rid], frees[rid], tree, target) if tree is not None else []
        if path:
            path = _shortcut(_drop_collinear(path), frees[rid])
            # Grid edges stay inside the set up to rasterisation; this exact check is
            # what the contract relies on.
            if not all(frees[rid].segment_ok(a, b) for a, b in zip(path, path[1:], strict=False)):
                path = []
        if not path and len(rest) > 1:
            path = alone(rid)
        out[rid] = path
    return out


def progress_path(
    start: Point,
    goal: Point,
    corridor: BaseGeometry,
    inflated: list[BaseGeometry] = (),  # type: ignore[assignment]
    *,
    min_gain_m: float = 0.5,
    resolution: float = 0.15,
    max_cells: int = 12_000,
) -> list[Point]:
    """When no path reaches the goal: a path to the free point nearest the goal that the
    robot can reach, or [] if that is not at least `min_gain_m` nearer than `start`.

    Far furniture is inflated most (its perception term grows with range), so a room
    full of it is closed at a distance and opens as the camera comes nearer and the
    world model keeps the more certain sighting (issue 12, "clutter freezes
    everything"). Driving to the reachable point nearest the goal is how the robot gets
    those nearer sightings. The grid tree is grown from the start; the point chosen is
    the reachable cell nearest the goal (ties: the shorter way). Like every candidate
    path it is advisory and checked exactly against the robot's sets.
    """
    free = _FreeSet(corridor, list(inflated))
    if corridor.is_empty or not free.point_ok(start):
        return []
    grid = _Grid([free], resolution, max_cells)
    tree = grid.tree_from(start)
    if tree is None:
        return []
    root, dist, pred = tree
    reached = np.flatnonzero(np.isfinite(dist))
    to_goal = np.hypot(grid.xs[reached] - goal[0], grid.ys[reached] - goal[1])
    best = int(reached[np.lexsort((dist[reached], np.round(to_goal, 6)))[0]])
    if math.dist(start, goal) - float(np.hypot(grid.xs[best] - goal[0], grid.ys[best] - goal[1])) < min_gain_m:
        return []
    chain = [best]
    while chain[-1] != root:
        chain.append(int(pred[chain[-1]]))
    path = [start] + [(float(grid.xs[i]), float(grid.ys[i])) for i in reversed(chain)]
    path = _shortcut(_drop_collinear(path), free)
    if not all(free.segment_ok(a, b) for a, b in zip(path, path[1:], strict=False)):
        return []
    return path


def _set_if(out: dict[str, list[Point]], rid: str, path: list[Point] | None) -> bool:
    if path is None:
        return False
    out[rid] = path
    return True


#: Offset (m) of detour waypoints outside an O⁺ corner, and the corner stride.
_DETOUR_OFFSET = 0.05
_DETOUR_STRIDE = 2


def _one_waypoint(start: Point, target: Point, free: _FreeSet) -> list[Point] | None:
    """The shortest start → corner → target detour around the O⁺ corners, or None.

    Most blocked straight lines are blocked by one obstacle; trying its corners (pushed
    slightly outward) is far cheaper than a grid search. Both legs are checked exactly.
    """
    if not len(free.plus):
        return None
    cand = _detour_corners(free.plus)
    # The answer is the shortest valid detour: test the corners in order of detour
    # length (stable: ties keep their order, as argmin over the valid ones does) and
    # stop at the first chunk that holds a valid one.
    length = np.hypot(*(cand - start).T) + np.hypot(*(cand - target).T)
    order = np.argsort(length, kind="stable")
    w = None
    for lo, hi in ((0, 32), (32, len(order))):
        chunk = cand[order[lo:hi]]
        if not len(chunk):
            break
        ok = ~free.points_hit_plus(chunk)
        if ok.any():
            ok[ok] = shapely.intersects_xy(free.corridor, chunk[ok, 0], chunk[ok, 1])  # = covers, for points
        if ok.any():
            # Both legs of every remaining corner in one pass.
            ends = chunk[ok]
            legs = free.segments_ok_pairs(np.concatenate([np.broadcast_to(start, ends.shape), np.broadcast_to(target, ends.shape)]),
                                          np.concatenate([ends, ends]))
            ok[ok] = legs[:len(ends)] & legs[len(ends):]
        hits = np.flatnonzero(ok)
        if len(hits):
            w = chunk[hits[0]]
            break
    if w is None:
        return None
    return [start, (float(w[0]), float(w[1])), target]


def _detour_corners(plus: np.ndarray) -> np.ndarray:
    """Every `_DETOUR_STRIDE`-th vertex of each O⁺ (its closing vertex left out), pushed
    `_DETOUR_OFFSET` away from the mean of those vertices; one pass for all sets."""
    xy, which = shapely.get_coordinates(plus, return_index=True)
    if len(xy) == 0:
        return np.empty((0, 2))
    counts = np.bincount(which, minlength=len(plus))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pos = np.arange(len(xy)) - starts[which]
    keep = (pos < counts[which] - 1) & (pos % _DETOUR_STRIDE == 0)
    xy, which = xy[keep], which[keep]
    n_kept = np.bincount(which, minlength=len(plus))
    # The mean of each set's vertices, summed row after row as ndarray.mean(axis=0)
    # does (so the corners are the same floats): the sets side by side, zero-padded.
    slot = np.arange(len(xy)) - np.concatenate([[0], np.cumsum(n_kept)[:-1]])[which]
    padded = np.zeros((len(plus), int(n_kept.max()), 2))
    padded[which, slot] = xy
    acc = padded[:, 0].copy()
    for j in range(1, padded.shape[1]):
        acc += padded[:, j]
    centre = acc / np.maximum(n_kept, 1)[:, None]
    d = xy - centre[which]
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return xy + _DETOUR_OFFSET * d / np.where(n > 1e-9, n, 1.0)


class _FreeSet:
    """A = corridor − ∪O⁺ without computing the union: exact predicates on its parts."""

    def __init__(self, corridor: BaseGeometry, inflated: list[BaseGeometry]) -> None:
        shapely.prepare(corridor)
        self.corridor = corridor
        self.plus = np.array([g for g in inflated if not g.is_empty], dtype=object)
        self.plus_bounds = shapely.bounds(self.plus) if len(self.plus) else np.empty((0, 4))
        if len(self.plus):
            shapely.prepare(self.plus)

    def hits_plus(self, geoms: np.ndarray) -> np.ndarray:
        """For each geometry, whether it intersects some O⁺. Exact: the pairs whose
        bounding boxes overlap (a necessary condition) are tested with shapely."""
        out = np.zeros(len(geoms), dtype=bool)
        if not len(self.plus) or not len(geoms):
            return out
        gb = shapely.bounds(geoms)
        pb = self.plus_bounds
        near = ((pb[:, None, 0] <= gb[None, :, 2]) & (gb[None, :, 0] <= pb[:, None, 2])
                & (pb[:, None, 1] <= gb[None, :, 3]) & (gb[None, :, 1] <= pb[:, None, 3]))
        ii, jj = np.nonzero(near)
        if len(ii):
            hit = shapely.intersects(self.plus[ii], geoms[jj])
            out[jj[hit]] = True
        return out

    def points_hit_plus(self, xy: np.ndarray) -> np.ndarray:
        """`hits_plus` for points given as an (N, 2) array (no point objects built)."""
        out = np.zeros(len(xy), dtype=bool)
        if not len(self.plus) or not len(xy):
            return out
        pb = self.plus_bounds
        x, y = xy[:, 0], xy[:, 1]
        near = (pb[:, None, 0] <= x) & (x <= pb[:, None, 2]) & (pb[:, None, 1] <= y) & (y <= pb[:, None, 3])
        ii, jj = np.nonzero(near)
        if len(ii):
            hit = shapely.intersects_xy(self.plus[ii], x[jj], y[jj])
            out[jj[hit]] = True
        return out

    def point_ok(self, p: Point) -> bool:
        pt = shapely.points(p)
        return bool(shapely.covers(self.corridor, pt)) and not (len(self.plus) and shapely.intersects(self.plus, pt).any())

    def segment_ok(self, a: Point, b: Point) -> bool:
        ln = shapely.linestrings([a, b]) if a != b else shapely.points(a)
        return bool(shapely.covers(self.corridor, ln)) and not (len(self.plus) and shapely.intersects(self.plus, ln).any())

    def segments_ok(self, a: Point, ends: list[Point] | np.ndarray) -> np.ndarray:
        """segment_ok(a, e) for every e, in one vectorised pass."""
        e = np.asarray(ends, dtype=float).reshape(-1, 2)
        return self.segments_ok_pairs(np.broadcast_to(np.asarray(a, dtype=float), e.shape), e)

    def segments_ok_pairs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """segment_ok(a[i], b[i]) for every i (the cheap O⁺ test first, the corridor test
        only for the segments that pass it)."""
        coords = np.empty((len(a), 2, 2))
        coords[:, 0] = a
        coords[:, 1] = b
        lines = shapely.linestrings(coords)
        ok = ~self.hits_plus(lines)
        if ok.any():
            ok[ok] = shapely.covers(self.corridor, lines[ok])
        return ok


class _Grid:
    """8-connected grid over the cells free for every robot given (raster AND)."""

    def __init__(self, frees: list[_FreeSet], resolution: float, max_cells: int) -> None:
        b = np.array([f.corridor.bounds for f in frees])
        minx, miny = float(b[:, 0].min()), float(b[:, 1].min())
        maxx, maxy = float(b[:, 2].max()), float(b[:, 3].max())
        h = max(resolution, math.sqrt((maxx - minx) * (maxy - miny) / max_cells))
        nx = max(1, int(math.ceil((maxx - minx) / h)))
        ny = max(1, int(math.ceil((maxy - miny) / h)))
        shift = 4
        scale = (1 << shift) / h

        def pix(rings: list[BaseGeometry]) -> list[np.ndarray]:
            if not rings:
                return []
            xy, which = shapely.get_coordinates(np.array(rings, dtype=object), return_index=True)
            q = np.round((xy - (minx + 0.5 * h, miny + 0.5 * h)) * scale).astype(np.int32)
            return np.split(q, np.flatnonzero(np.diff(which)) + 1)

        free_all = np.ones((ny, nx), dtype=np.uint8)
        for f in frees:
            mask = np.zeros((ny, nx), dtype=np.uint8)
            parts = polygons_of(f.corridor)
            cv2.fillPoly(mask, pix([p.exterior for p in parts]), 1, lineType=cv2.LINE_8, shift=shift)
            holes = pix([r for p in parts for r in p.interiors])
            if holes:
                cv2.fillPoly(mask, holes, 0, lineType=cv2.LINE_8, shift=shift)
            blocked = pix([p.exterior for g in f.plus for p in polygons_of(g)])
            if blocked:
                cv2.fillPoly(mask, blocked, 0, lineType=cv2.LINE_8, shift=shift)
            free_all &= mask
        # Keep cells whose 8 neighbours are free too: a grid edge reaches h·√2/2 from a
        # cell centre; rasterisation error is left to the exact check of the result.
        cells_ok = cv2.erode(free_all, np.ones((3, 3), np.uint8), borderValue=0).astype(bool)
        cells = np.flatnonzero(cells_ok.ravel())
        n = len(cells)
        cy, cx = np.divmod(cells, nx)
        self.xs = minx + (cx + 0.5) * h
        self.ys = miny + (cy + 0.5) * h
        self.frees = frees
        #: CSR adjacency (indptr, neighbour indices, edge lengths), None without free cells.
        self.graph: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if n == 0:
            return
        # CSR built directly: row = cell, columns = its free neighbours.
        pad = np.full((ny + 2, nx + 2), -1, dtype=np.int32)
        pad[cy + 1, cx + 1] = np.arange(n, dtype=np.int32)
        diag = h * math.sqrt(2.0)
        offsets = ((0, 1, h), (0, -1, h), (1, 0, h), (-1, 0, h), (1, 1, diag), (1, -1, diag), (-1, 1, diag), (-1, -1, diag))
        nbr = np.stack([pad[cy + 1 + dy, cx + 1 + dx] for dy, dx, _ in offsets], axis=1)
        lengths = np.broadcast_to(np.array([o[2] for o in offsets]), nbr.shape)
        has = nbr >= 0
        indptr = np.concatenate([[0], np.cumsum(has.sum(axis=1))]).astype(np.int32)
        self.graph = (indptr, nbr[has], lengths[has])

    def tree_from(self, target: Point) -> tuple[int, np.ndarray, np.ndarray] | None:
        """Shortest-path tree rooted at the cell the target joins (for every robot)."""
        if self.graph is None:
            return None
        root = _attach(target, self.xs, self.ys, self.frees)
        if root is None:
            return None
        dist, pred = dijkstra_tree(*self.graph, root)
        return root, dist, pred

    def path_from(self, start: Point, free: _FreeSet, tree: tuple[int, np.ndarray, np.ndarray], target: Point) -> list[Point]:
        root, dist, pred = tree
        node = _attach(start, self.xs, self.ys, [free], usable=np.isfinite(dist))
        if node is None:
            return []
        chain = [node]
        while chain[-1] != root:
            chain.append(int(pred[chain[-1]]))
        return [start] + [(float(self.xs[i]), float(self.ys[i])) for i in chain] + [target]


def _target(goal: Point, frees: list[_FreeSet], goal_region: BaseGeometry | None, clearance: float = 0.0) -> Point | None:
    """The goal point if it is free for every robot, else the nearest such point of the
    goal region (with some clearance when there is room), else None."""
    if all(f.point_ok(goal) for f in frees):
        return (float(goal[0]), float(goal[1]))
    if goal_region is None:
        return None
    gp = shapely.Point(goal)
    reach = goal_region
    for f in frees:
        reach = reach.intersection(f.corridor)
        near = list(f.plus[shapely.intersects(f.plus, goal_region)]) if len(f.plus) else []
        if near and not reach.is_empty:
            reach = reach.difference(near[0] if len(near) == 1 else shapely.unary_union(near))
        if reach.is_empty:
            return None
    # Prefer a point with some clearance, so the grid search can attach to it.
    inner = reach.buffer(-clearance, quad_segs=2) if clearance > 0.0 else reach
    if not inner.is_empty:
        reach = inner
    # The reachable point of the goal region nearest the goal point, nudged inside.
    p = nearest_points(reach, gp)[0]
    rp = reach.representative_point()
    for t in (0.0, 0.01, 0.05, 0.2, 0.5, 1.0):
        q = (p.x + t * (rp.x - p.x), p.y + t * (rp.y - p.y))
        if all(f.point_ok(q) for f in frees):
            return q
    return None


def _attach(
    p: Point, cx: np.ndarray, cy: np.ndarray, frees: list[_FreeSet], *, usable: np.ndarray | None = None, tries: int = 48
) -> int | None:
    """Nearest grid cell joined to p by a segment free for every given robot."""
    d = np.hypot(cx - p[0], cy - p[1])
    if usable is not None:
        d = np.where(usable, d, np.inf)
    k = min(tries, len(d))
    if k == 0:
        return None
    order = np.argpartition(d, k - 1)[:k] if k < len(d) else np.arange(len(d))
    order = order[np.lexsort((order, d[order]))]
    order = order[np.isfinite(d[order])]
    if len(order) == 0:
        return None
    # The nearest few first: usually one of them is visible.
    for chunk in (order[:8], order[8:]):
        if len(chunk) == 0:
            continue
        ends = [(float(cx[i]), float(cy[i])) for i in chunk]
        ok = np.ones(len(chunk), dtype=bool)
        for f in frees:
            ok &= f.segments_ok(p, ends)
        hits = np.flatnonzero(ok)
        if len(hits):
            return int(chunk[hits[0]])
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
        j = i + 1
        if i + 2 < n:
            ok = free.segments_ok(pts[i], pts[i + 2 :])
            hits = np.flatnonzero(ok)
            if len(hits):
                j = i + 2 + int(hits[-1])
        out.append(pts[j])
        i = j
    return out
