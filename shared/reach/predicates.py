"""Safety predicates η_obs, η_cor, η_int of paper eq. 12 on reachable tubes.

Frame: world frame, metres, seconds.  Inputs are the 2-D position+footprint
step sets of a :class:`~shared.reach.tube.Tube`: centers (B, N, 2),
generators (B, N, 2, m).  Constraints are compiled once per scene
(:func:`compile_obstacles`, :func:`compile_corridor`) into segment arrays.

Every test is exact up to a tolerance ``TOL`` that is applied on the
conservative side: a set within ``TOL`` metres of an obstacle counts as
intersecting, a set within ``TOL`` of the corridor boundary counts as leaving
it.  The predicates are therefore never optimistic.

Method (exact for convex 2-D zonotopes Z and arbitrary polygons P with holes):

* point in zonotope: p ∈ ⟨c, G⟩ iff |nᵢ·(p − c)| ≤ Σⱼ |nᵢ·gⱼ| for every unit
  normal nᵢ ⊥ gᵢ (the facet normals of a 2-D zonotope) and the two axes (which
  make the test exact for degenerate, segment-like sets);
* segment [a, b] meets Z iff the midpoint lies in Z ⊕ ⟨0, (b − a)/2⟩ (a point
  test with one extra generator);
* Z ∩ P ≠ ∅ iff some boundary segment of P (exterior and holes) meets Z, or
  the center of Z lies in P (Z is connected: if no boundary segment meets it,
  it lies wholly in the interior or wholly in the exterior);
* Z ⊆ C iff no boundary segment of C meets Z and the center of Z is in C;
* Z₁ ∩ Z₂ ≠ ∅ iff c₂ − c₁ ∈ ⟨0, [G₁, G₂]⟩ (Althoff 2010 thesis, Sec. 2.2).

Axis-aligned bounding boxes are used as an exact prefilter (the box test is
the axis-direction part of the point test); the exact tests run on the
surviving (set, segment) and (set, set) pairs only, as compiled loops
(:mod:`shared.reach._kernels`) that stop at the first result that decides.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon

from ._errors import ReachInputError
from ._lazy import lazy_module
from .tube import Tube

# The compiled loops (numba), imported when a predicate first runs.
_kernels = lazy_module(f"{__package__}._kernels")

__all__ = [
    "TOL",
    "CompiledCorridor",
    "CompiledObstacles",
    "PredicateResult",
    "StepwiseObstacles",
    "compile_corridor",
    "compile_obstacles",
    "concat_obstacles",
    "eta_cor",
    "eta_int",
    "eta_obs",
    "sets_intersect_sets",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

TOL = 1e-9
"""Metres; applied on the conservative side of every comparison."""


# --------------------------------------------------------------------------
# compiled constraints
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Segments:
    """Boundary segments: midpoints, half vectors, unit normals, bounding boxes, owner index."""

    mid: FloatArray  # (S, 2)
    half: FloatArray  # (S, 2)
    normal: FloatArray  # (S, 2) unit, zero for degenerate segments
    lo: FloatArray  # (S, 2)
    hi: FloatArray  # (S, 2)
    a: FloatArray  # (S, 2) start points (for point-in-polygon)
    b: FloatArray  # (S, 2) end points
    owner: IntArray  # (S,)


def _make_segments(a: FloatArray, b: FloatArray, owner: IntArray) -> _Segments:
    half = 0.5 * (b - a)
    n = np.stack([-half[:, 1], half[:, 0]], axis=-1)
    ln = np.sqrt((n * n).sum(axis=-1, keepdims=True))
    n = np.where(ln > 0, n / np.where(ln > 0, ln, 1.0), 0.0)
    return _Segments(
        mid=0.5 * (a + b),
        half=half,
        normal=n,
        lo=np.minimum(a, b),
        hi=np.maximum(a, b),
        a=a,
        b=b,
        owner=owner,
    )


@dataclass(frozen=True, eq=False)
class CompiledObstacles:
    """K obstacle regions (polygons with holes allowed) as boundary segments.

    Attributes:
        count: K.
        seg: all boundary segments; ``seg.owner`` is the obstacle index.
        lo, hi: (K, 2) obstacle bounding boxes.
        seg_start: (K + 1,) offsets: obstacle i owns segments seg_start[i]:seg_start[i+1].
    """

    count: int
    seg: _Segments
    lo: FloatArray
    hi: FloatArray
    seg_start: IntArray


@dataclass(frozen=True, eq=False)
class CompiledCorridor:
    """Admissible region (Polygon or MultiPolygon, non-convex, holes allowed) as boundary segments."""

    seg: _Segments
    lo: FloatArray  # (2,)
    hi: FloatArray  # (2,)
    area: float


def _rings_of(geom: Any, argument: str) -> list[FloatArray]:
    """Closed rings (k, 2) (first vertex not repeated) of a Polygon/MultiPolygon/(k,2) array."""
    if isinstance(geom, (Polygon, MultiPolygon)):
        if geom.is_empty:
            raise ReachInputError(argument, "a non-empty polygon", "an empty geometry")
        if not geom.is_valid:
            raise ReachInputError(
                argument, "a valid polygon (shapely is_valid)", shapely.is_valid_reason(geom)
            )
        if geom.area <= 0:
            raise ReachInputError(argument, "a polygon with positive area", "zero area")
        polys = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
        rings: list[FloatArray] = []
        for p in polys:
            for ring in [p.exterior, *p.interiors]:
                xy = np.asarray(ring.coords, dtype=np.float64)[:-1, :2]
                rings.append(xy)
        return rings
    try:
        arr = np.asarray(geom, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ReachInputError(
            argument, "a shapely Polygon or a (k, 2) vertex array", type(geom).__name__
        ) from exc
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise ReachInputError(argument, "a (k, 2) vertex array with k >= 3", f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ReachInputError(argument, "finite vertex coordinates", "NaN or inf")
    poly = Polygon(arr)
    if not poly.is_valid or poly.area <= 0:
        raise ReachInputError(
            argument, "a simple polygon with positive area", "invalid or degenerate vertices"
        )
    if np.allclose(arr[0], arr[-1]):
        arr = arr[:-1]
    return [arr]


def _ring_segments(rings: Iterable[FloatArray]) -> tuple[FloatArray, FloatArray]:
    a = np.concatenate([r for r in rings], axis=0)
    b = np.concatenate([np.roll(r, -1, axis=0) for r in rings], axis=0)
    keep = np.any(a != b, axis=1)
    return a[keep], b[keep]


def _shapely_segments(geoms: Sequence[Any], argument: str) -> tuple[FloatArray, FloatArray, IntArray, FloatArray, FloatArray]:
    """Boundary segments (a, b, owner) and bounding boxes (lo, hi) of shapely Polygons and
    MultiPolygons, every ring of every one in a few vectorised calls: the same segments,
    in the same order, as `_rings_of` + `_ring_segments` one polygon at a time (each
    ring's coordinates as GEOS holds them, closed: a = all but the last, b = all but the
    first, which is `np.roll(ring, -1)` of the ring without its closing vertex). A
    geometry that `_rings_of` refuses is refused by it, with its error."""
    arr = np.empty(len(geoms), dtype=object)
    arr[:] = list(geoms)
    bad = shapely.is_empty(arr) | ~shapely.is_valid(arr)
    bad |= ~bad & ~(shapely.area(arr) > 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        _rings_of(geoms[i], argument.format(i=i))  # raises, naming the geometry and why
        raise ReachInputError(argument.format(i=i), "a valid, non-empty polygon with positive area",
                              shapely.is_valid_reason(geoms[i]))
    parts, part_owner = shapely.get_parts(arr, return_index=True)
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    xy, ring_of = shapely.get_coordinates(rings, return_index=True)
    # A ring's last coordinate closes it (equal to its first): not a start point; its
    # first is not an end point.
    last = np.ones(len(ring_of), dtype=bool)
    last[:-1] = ring_of[1:] != ring_of[:-1]
    first = np.ones(len(ring_of), dtype=bool)
    first[1:] = ring_of[1:] != ring_of[:-1]
    a, b = xy[~last], xy[~first]
    owner = part_owner[ring_part[ring_of[~last]]].astype(np.int64)
    keep = np.any(a != b, axis=1)
    # Each geometry's points are one run, in order (every one has some: none is empty).
    point_owner = part_owner[ring_part[ring_of]]
    runs = np.flatnonzero(np.concatenate([[True], point_owner[1:] != point_owner[:-1]]))
    lo, hi = np.minimum.reduceat(xy, runs, axis=0), np.maximum.reduceat(xy, runs, axis=0)
    return a[keep], b[keep], owner[keep], lo, hi


def _compile_obstacles_loop(polygons: Sequence[Any]) -> CompiledObstacles:
    """`compile_obstacles` one polygon at a time, ring by ring (any input it takes; the
    vectorised path must give what this gives, `tests/reach/test_compile_sets.py`)."""
    a_all, b_all, owners = [], [], []
    los, his = [], []
    start = [0]
    for i, geom in enumerate(polygons):
        rings = _rings_of(geom, f"polygons[{i}]")
        ra, rb = _ring_segments(rings)
        a_all.append(ra)
        b_all.append(rb)
        owners.append(np.full(ra.shape[0], i, dtype=np.int64))
        pts = np.concatenate(rings, axis=0)
        los.append(pts.min(axis=0))
        his.append(pts.max(axis=0))
        start.append(start[-1] + ra.shape[0])
    seg = _make_segments(np.concatenate(a_all), np.concatenate(b_all), np.concatenate(owners))
    return CompiledObstacles(len(los), seg, np.array(los), np.array(his), np.array(start, dtype=np.int64))


def compile_obstacles(polygons: Sequence[Any]) -> CompiledObstacles:
    """Compile obstacles once per scene.

    Args:
        polygons: sequence of shapely ``Polygon``/``MultiPolygon`` (convex or not,
            holes allowed; a point inside a hole is *not* in the obstacle) or
            (k, 2) vertex arrays.  May be empty (no obstacles).
    """
    if isinstance(polygons, (Polygon, MultiPolygon, np.ndarray)):
        raise ReachInputError("polygons", "a sequence of polygons", type(polygons).__name__)
    K = len(polygons)
    if K == 0:
        empty = np.zeros((0, 2))
        seg = _make_segments(empty, empty, np.zeros(0, dtype=np.int64))
        return CompiledObstacles(0, seg, empty, empty, np.zeros(1, dtype=np.int64))
    if K > 1 and all(isinstance(g, (Polygon, MultiPolygon)) for g in polygons):
        # What the gate compiles for every robot at every new scene: vectorised (a single
        # polygon, as each band of a person's growth is, is quicker on the loop).
        a, b, owner, lo, hi = _shapely_segments(polygons, "polygons[{i}]")
        starts = np.zeros(K + 1, dtype=np.int64)
        np.cumsum(np.bincount(owner, minlength=K), out=starts[1:])
        return CompiledObstacles(K, _make_segments(a, b, owner), lo, hi, starts)
    return _compile_obstacles_loop(polygons)


def concat_obstacles(parts: Sequence[CompiledObstacles]) -> CompiledObstacles:
    """The obstacles of `parts`, in order, as one compiled set (no geometry recomputed).

    Equal to ``compile_obstacles`` of the concatenated polygon lists; lets a caller
    compile what does not change (static obstacles) once and recompile only the rest
    (dynamic obstacles re-inflated every cycle)."""
    if isinstance(parts, CompiledObstacles) or not all(isinstance(p, CompiledObstacles) for p in parts):
        raise ReachInputError("parts", "a sequence of CompiledObstacles", type(parts).__name__)
    parts = [p for p in parts if p.count > 0]
    if not parts:
        return compile_obstacles([])
    if len(parts) == 1:
        return parts[0]
    offsets = np.cumsum([0] + [p.count for p in parts])
    seg_offsets = np.cumsum([0] + [int(p.seg_start[-1]) for p in parts])

    def cat(name: str) -> FloatArray:
        return np.concatenate([getattr(p.seg, name) for p in parts], axis=0)

    seg = _Segments(mid=cat("mid"), half=cat("half"), normal=cat("normal"), lo=cat("lo"), hi=cat("hi"),
                    a=cat("a"), b=cat("b"),
                    owner=np.concatenate([p.seg.owner + off for p, off in zip(parts, offsets, strict=False)]))
    starts = np.concatenate([[0]] + [p.seg_start[1:] + off for p, off in zip(parts, seg_offsets, strict=False)])
    return CompiledObstacles(int(offsets[-1]), seg, np.concatenate([p.lo for p in parts]),
                             np.concatenate([p.hi for p in parts]), starts.astype(np.int64))


def compile_corridor(geom: Any) -> CompiledCorridor:
    """Compile the safe corridor (shapely Polygon/MultiPolygon or (k, 2) vertices) once per scene."""
    if geom is None:
        raise ReachInputError(
            "geom", "a Polygon or MultiPolygon (use corridor=None in the gate for 'unknown')", None
        )
    rings = _rings_of(geom, "geom")
    a, b = _ring_segments(rings)
    pts = np.concatenate(rings, axis=0)
    area = (
        float(geom.area)
        if isinstance(geom, (Polygon, MultiPolygon))
        else float(Polygon(rings[0]).area)
    )
    return CompiledCorridor(
        _make_segments(a, b, np.zeros(a.shape[0], dtype=np.int64)), pts.min(0), pts.max(0), area
    )


# --------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------


_DIRS = np.stack(
    [np.cos(np.arange(8) * np.pi / 8), np.sin(np.arange(8) * np.pi / 8)], axis=-1
)  # (8, 2)


def _f64(a: Any) -> FloatArray:
    """`a` as the C-contiguous float64 array the compiled kernels take (no copy if it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class _SetData:
    """Flattened 2-D sets with facet normals and supports precomputed."""

    c: FloatArray  # (P, 2)
    G: FloatArray  # (P, 2, m)
    N: FloatArray  # (P, m, 2) unit facet normals
    h: FloatArray  # (P, m) support of ⟨0, G⟩ along N
    r: FloatArray  # (P, 2) interval-hull radius
    s: FloatArray  # (P, 8) support of ⟨0, G⟩ along _DIRS (includes the axes)
    rin: FloatArray  # (P,) radius of a disc around c inside the set (0 if degenerate)

    def rows(self, start: int, stop: int) -> _SetData:
        """Sets start..stop-1 (views: every field is per set)."""
        sl = slice(start, stop)
        return _SetData(c=self.c[sl], G=self.G[sl], N=self.N[sl], h=self.h[sl], r=self.r[sl],
                        s=self.s[sl], rin=self.rin[sl])


def _set_data(c: FloatArray, G: FloatArray) -> _SetData:
    """Set data of the 2-D sets ⟨c, G⟩ (c (P, 2), G (P, 2, m)), computed by the compiled
    kernel (:func:`shared.reach._kernels.set_data`)."""
    G = _f64(G)
    N, h, r, s, rin = _kernels.set_data(G, _DIRS)
    return _SetData(c=_f64(c), G=G, N=N, h=h, r=r, s=s, rin=rin)


def _padded(sd: _SetData, m: int) -> _SetData:
    """The same sets with zero generators appended up to `m` (a zero generator adds
    nothing to a set: zero normal, zero support; `rin` ignores it)."""
    extra = m - sd.G.shape[-1]
    if extra <= 0:
        return sd
    P = sd.c.shape[0]
    return _SetData(c=sd.c, G=np.concatenate([sd.G, np.zeros((P, 2, extra))], axis=-1),
                    N=np.concatenate([sd.N, np.zeros((P, extra, 2))], axis=1),
                    h=np.concatenate([sd.h, np.zeros((P, extra))], axis=-1), r=sd.r, s=sd.s, rin=sd.rin)


def _concat_sets(parts: Sequence[_SetData]) -> _SetData:
    if len(parts) == 1:
        return parts[0]
    return _SetData(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("c", "G", "N", "h", "r", "s", "rin")))


def _tube_box(tube: Tube) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned box (lo, hi) of every position set of a tube, cached on the tube."""
    def build() -> tuple[FloatArray, FloatArray]:
        r = np.abs(tube.pos_generators).sum(axis=-1)  # (B, N, 2) half-widths
        return (tube.pos_centers - r).reshape(-1, 2).min(axis=0), (tube.pos_centers + r).reshape(-1, 2).max(axis=0)

    return tube.memo("box", build)


def _build_tube_sets(tube: Tube) -> _SetData:
    B, N = tube.pos_centers.shape[:2]
    return _set_data(tube.pos_centers.reshape(B * N, 2), tube.pos_generators.reshape(B * N, 2, -1))


def _tube_sets(tube: Tube) -> _SetData:
    """Set data of all (B·N) position sets of a tube, candidate-major, computed once per
    tube batch: a tube cut from a batch (one robot's candidates, a committed tube) takes
    its rows of the batch's (the data is per set, so they are the same numbers)."""
    N = tube.n_steps
    return tube.memo_rows("sets", _build_tube_sets, lambda sd, sl: sd.rows(sl.start * N, sl.stop * N))


@dataclass(frozen=True, eq=False)
class PredicateResult:
    """Outcome of one predicate for B candidates over N steps.

    Attributes:
        ok: (B,) True where the predicate holds at every step.
        violated: (B, N) True at steps found to fail; exact up to and including
            the first violating step (η_int prunes tests after it, so later
            steps may be missing there).
        step: (B,) first violating step (time order) or -1.
        index: (B,) obstacle index / position in ``others`` of that violation, or -1.
        t0, t1: (B,) time interval of that step (NaN if none).
        robot_id: per candidate, the other robot's id for η_int (None otherwise).
    """

    ok: BoolArray
    violated: BoolArray
    step: IntArray
    index: IntArray
    t0: FloatArray
    t1: FloatArray
    robot_id: tuple[str | None, ...]


def _result(tube: Tube, viol_idx: IntArray, ids: Sequence[str] | None = None) -> PredicateResult:
    """From (B, N) array of the smallest violated index per step (-1 = none)."""
    ok, step, idx, t0, t1 = _kernels.first_violations(viol_idx, _f64(tube.t0), _f64(tube.t1))
    rid: tuple[str | None, ...] = (
        tuple(None if i < 0 else ids[i] for i in idx.tolist()) if ids is not None else (None,) * ok.shape[0]
    )
    return PredicateResult(
        ok=ok, violated=viol_idx >= 0, step=step, index=idx, t0=t0, t1=t1, robot_id=rid
    )


def slice_result(r: PredicateResult, sl: slice) -> PredicateResult:
    """Candidates ``sl`` of a result (for batched multi-robot evaluation)."""
    return PredicateResult(
        ok=r.ok[sl],
        violated=r.violated[sl],
        step=r.step[sl],
        index=r.index[sl],
        t0=r.t0[sl],
        t1=r.t1[sl],
        robot_id=r.robot_id[sl],
    )


def _require_tube(tube: Any) -> Tube:
    if not isinstance(tube, Tube):
        raise ReachInputError("tube", "a Tube (from reach_tube)", type(tube).__name__)
    return tube


@dataclass(frozen=True, eq=False)
class StepwiseObstacles:
    """Obstacle sets that grow over the horizon: ``bands`` are (start, stop, obstacles)
    covering steps [start, stop) in order, every band listing the same obstacles in the
    same order (so indices in certificates agree).

    A dynamic obstacle's unsafe set at step k only has to hold it at every time of that
    step, [t0_k, t1_k] (DESIGN rule 2 asks for [t_observed, t_now + T] as a whole): a set
    per band that holds it at every time of the band's steps is sound and far less
    conservative for the early steps. For an untracked person that is the disc of the
    band's last time (it only grows); a tracked person's set moves, so its band set spans
    the band's first and last times (services/reach/stepwise.py).
    """

    bands: tuple[tuple[int, int, CompiledObstacles], ...]

    def __post_init__(self) -> None:
        if not self.bands:
            raise ReachInputError("bands", "at least one (start, stop, obstacles) band", "none")
        expect = 0
        counts = set()
        for i, (start, stop, obs) in enumerate(self.bands):
            if start != expect or stop <= start:
                raise ReachInputError(
                    f"bands[{i}]", f"steps [{expect}, stop) with stop > start", (start, stop)
                )
            if not isinstance(obs, CompiledObstacles):
                raise ReachInputError(f"bands[{i}]", "CompiledObstacles", type(obs).__name__)
            counts.add(obs.count)
            expect = stop
        if len(counts) != 1:
            raise ReachInputError(
                "bands", "the same obstacles in every band", f"counts {sorted(counts)}"
            )

    @property
    def steps(self) -> int:
        return self.bands[-1][1]


def eta_obs(tube: Tube, obstacles: CompiledObstacles | StepwiseObstacles) -> PredicateResult:
    """η_obs: every step set (with footprint) misses every obstacle (paper eq. 12, first line).

    With `StepwiseObstacles`, step k is tested against the band that contains it."""
    tube = _require_tube(tube)
    n = tube.n_steps
    if isinstance(obstacles, StepwiseObstacles):
        if obstacles.steps < n:
            raise ReachInputError(
                "obstacles", f"bands covering the tube's {n} steps", obstacles.steps
            )
        # Bands may cover more steps than the tube (its stop phase length varies per
        # cycle): the bands past the tube's end are simply not needed.
        bands = [(start, min(stop, n), obs) for start, stop, obs in obstacles.bands if start < n]
    elif isinstance(obstacles, CompiledObstacles):
        bands = [(0, n, obstacles)]
    else:
        raise ReachInputError(
            "obstacles", "CompiledObstacles (from compile_obstacles)", type(obstacles).__name__
        )
    B = tube.n_candidates
    K = bands[0][2].count  # every band lists the same obstacles
    first = np.full(B * n, K, dtype=np.int64)
    if K > 0:
        sd = _tube_sets(tube)
        for start, stop, obs in bands:
            seg = obs.seg
            _kernels.obstacle_hits(sd.c, sd.r, sd.N, sd.h, sd.G, n, start, stop, obs.lo, obs.hi, obs.seg_start,
                                   seg.mid, seg.half, seg.normal, seg.lo, seg.hi, seg.a, seg.b, TOL, first)
    viol = np.where(first < K, first, -1).reshape(B, n)
    return _result(tube, viol)


def eta_cor(tube: Tube, corridor: CompiledCorridor) -> PredicateResult:
    """η_cor: every step set (with footprint) lies inside the corridor (paper eq. 12, second line)."""
    tube = _require_tube(tube)
    if not isinstance(corridor, CompiledCorridor):
        raise ReachInputError(
            "corridor", "CompiledCorridor (from compile_corridor)", type(corridor).__name__
        )
    B, N = tube.pos_centers.shape[:2]
    sd = _tube_sets(tube)
    seg = corridor.seg
    bad = _kernels.corridor_exits(sd.c, sd.r, sd.N, sd.h, sd.G, corridor.lo, corridor.hi, seg.mid, seg.half,
                                  seg.normal, seg.lo, seg.hi, seg.a, seg.b, TOL)
    viol = np.where(bad, 0, -1).reshape(B, N)
    return _result(tube, viol)


def sets_intersect_sets(
    c1: FloatArray, G1: FloatArray, c2: FloatArray, G2: FloatArray
) -> BoolArray:
    """Exact pairwise test Z1 ∩ Z2 ≠ ∅ for aligned batches (Q, 2)/(Q, 2, m1) and (Q, 2)/(Q, 2, m2).

    Z1 ∩ Z2 ≠ ∅ ⇔ c2 − c1 ∈ ⟨0, [G1, G2]⟩ (Althoff 2010, Sec. 2.2), tested
    with the facet normals of [G1, G2] (their perps) and fixed directions
    including the axes (exact also for degenerate sets); conservative by ``TOL``.
    """
    c1a = np.asarray(c1, np.float64)
    c2a = np.asarray(c2, np.float64)
    if c1a.ndim != 2 or c1a.shape[1] != 2 or c2a.shape != c1a.shape:
        raise ReachInputError("c2", f"shape {c1a.shape} matching c1 of shape (Q, 2)", c2a.shape)
    G1a = np.asarray(G1, np.float64)
    G2a = np.asarray(G2, np.float64)
    if G1a.ndim != 3 or G1a.shape[:2] != c1a.shape or G2a.ndim != 3 or G2a.shape[:2] != c2a.shape:
        raise ReachInputError(
            "G1", "shapes (Q, 2, m1) and (Q, 2, m2) matching the centers", (G1a.shape, G2a.shape)
        )
    z1, z2 = _set_data(c1a, G1a), _set_data(c2a, G2a)
    return _kernels.pairs_meet(z1.c, z1.N, z1.G, z1.h, z1.s, z2.c, z2.N, z2.G, z2.h, z2.s, _DIRS, TOL)


def eta_int(
    tube: Tube,
    others: Sequence[tuple[str, Tube]],
    *,
    time_agnostic: bool = False,
    time_tol: float = 1e-9,
) -> PredicateResult:
    """η_int: no step set meets another robot's step set over overlapping time intervals.

    Args:
        tube: this robot's candidates (B, N).
        others: (robot_id, tube) pairs; every candidate of an other tube is
            treated as a set that robot may occupy.
        time_agnostic: compare against every step of every other tube regardless of time.
        time_tol: closed intervals [t0, t1] overlap when t0 ≤ t1' + tol and t0' ≤ t1 + tol.

    The reported ``index`` is the position in ``others``; ``robot_id`` its id.
    """
    tube = _require_tube(tube)
    for j, item in enumerate(others):
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], Tube)):
            raise ReachInputError(f"others[{j}]", "a (robot_id, Tube) pair", type(item).__name__)
    return eta_int_unchecked(tube, others, time_agnostic=time_agnostic, time_tol=time_tol)


def eta_int_unchecked(
    tube: Tube,
    others: Sequence[tuple[str, Tube]],
    *,
    time_agnostic: bool = False,
    time_tol: float = 1e-9,
) -> PredicateResult:
    """Kernel of :func:`eta_int` (arguments validated by the caller).

    Per set, the smallest index in ``others`` of a tube it meets (ascending scan, stops at
    the first hit): first the definite hits (the inscribed discs around both centres
    overlap) of every step, then the exact test only where it can still change the
    result: the steps up to each candidate's first definite hit, the others before a
    set's definite hit. Steps after that are not tested exactly (see `PredicateResult`)."""
    ids = [str(rid) for rid, _ in others]
    B, N = tube.pos_centers.shape[:2]
    if not others:
        return _result(tube, np.full((B, N), -1, dtype=np.int64), ids)
    m_max = max(int(t.pos_generators.shape[-1]) for _, t in others)
    # Prefilter: a tube whose bounding box over all its steps misses this tube's box
    # cannot meet it (every set lies in its box), so it never enters the pair tests.
    # Only the work shrinks: `oown` keeps each entry's index in `others`.
    lo, hi = _tube_box(tube)
    boxes = [_tube_box(ot) for _, ot in others]
    olo = np.array([b[0] for b in boxes])
    ohi = np.array([b[1] for b in boxes])
    missed: list[bool] = np.asarray(((olo > hi + TOL) | (ohi < lo - TOL)).any(axis=1)).tolist()
    near = [j for j, m in enumerate(missed) if not m]
    if not near:
        return _result(tube, np.full((B, N), -1, dtype=np.int64), ids)
    sd_l, ot0_l, ot1_l, sizes = [], [], [], []
    for j in near:
        ot = others[j][1]
        Bo, No = ot.pos_centers.shape[:2]
        # The other tube's set data is computed once per tube (cached on it): a team's
        # committed tubes are met by every robot of the cycle.
        sd_l.append(_padded(_tube_sets(ot), m_max))
        ot0_l.append(ot.t0 if Bo == 1 else np.tile(ot.t0, Bo))
        ot1_l.append(ot.t1 if Bo == 1 else np.tile(ot.t1, Bo))
        sizes.append(Bo * No)
    ot0 = np.concatenate(ot0_l)
    ot1 = np.concatenate(ot1_l)
    oown = np.repeat(np.array(near, dtype=np.int64), sizes)
    z1 = _tube_sets(tube)
    z2 = _concat_sets(sd_l)
    first = _kernels.robot_hits(z1.c, z1.N, z1.G, z1.h, z1.s, z1.rin, _f64(tube.t0), _f64(tube.t1),
                                z2.c, z2.N, z2.G, z2.h, z2.s, z2.rin, _f64(ot0), _f64(ot1), oown, len(others),
                                bool(time_agnostic), float(time_tol), _DIRS, TOL)
    viol = np.where(first < len(others), first, -1).reshape(B, N)
    return _result(tube, viol, ids)
