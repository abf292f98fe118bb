"""Conversion between `contracts.Polygon` and shapely geometry, and polygon validity.

Conventions: world or body frame as stated by the caller, metres; contracts.Polygon
rings carry no closing vertex. A "region" here is a shapely Polygon or MultiPolygon.
"""

from __future__ import annotations

import functools
import math
import weakref
from collections.abc import Callable, Hashable, Sequence
from functools import lru_cache
from typing import Any, TypeAlias

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from contracts.pipeline import Polygon

Region: TypeAlias = shapely.Polygon | shapely.MultiPolygon


class DegeneratePolygon(ValueError):
    """A polygon is NaN, has no area, or stays invalid after repair; `what` names it."""

    def __init__(self, what: str, message: str) -> None:
        super().__init__(f"{what}: {message}")
        self.what = what


def to_shapely(poly: Polygon) -> shapely.Polygon:
    return shapely.Polygon(poly.exterior, poly.holes)


def to_shapely_many(polys: Sequence[Polygon]) -> list[shapely.Polygon]:
    """`to_shapely` of each, in order: polygons without holes in one vectorised call (the
    same rings, closed as shapely closes them), the rest one by one. For the sets the
    reach gate builds for every robot at every new scene."""
    out: list[shapely.Polygon | None] = [None] * len(polys)
    plain = [i for i, p in enumerate(polys) if not p.holes]
    if plain:
        coords = np.concatenate([np.asarray(polys[i].exterior, dtype=np.float64) for i in plain])
        ring = np.repeat(np.arange(len(plain)), [len(polys[i].exterior) for i in plain])
        for i, g in zip(plain, shapely.polygons(shapely.linearrings(coords, indices=ring)), strict=True):
            out[i] = g
    for i, p in enumerate(polys):
        if p.holes:
            out[i] = to_shapely(p)
    return out


def polygon_contract(poly: shapely.Polygon) -> Polygon:
    """One valid shapely Polygon → contracts.Polygon (no closing vertex).

    Built without re-validation: the rings come from a valid polygon as finite floats,
    which is everything the contract checks (≥ 3 exterior vertices), and this runs for
    every set of every cycle.
    """
    if shapely.get_num_interior_rings(poly):
        return polygon_contracts([poly])[0]  # (all rings in one pass)
    ext = shapely.get_coordinates(shapely.get_exterior_ring(poly))[:-1]
    if len(ext) < 3 or not np.isfinite(ext).all():
        raise DegeneratePolygon("polygon", f"cannot export a ring of {len(ext)} vertices")
    return Polygon.model_construct(exterior=list(map(tuple, ext.tolist())), holes=[])


def polygon_contracts(polys: list[shapely.Polygon]) -> list[Polygon]:
    """`polygon_contract` for many polygons in one vectorised coordinate pass (the
    inflated sets of every robot and the corridors are exported every cycle)."""
    if not polys:
        return []
    arr = np.asarray(polys, dtype=object)
    if shapely.is_empty(arr).any():
        raise DegeneratePolygon("polygon", "cannot export a ring of 0 vertices")
    n_rings = shapely.get_num_interior_rings(arr).tolist()
    if any(n_rings):
        rings = shapely.get_rings(arr)
        xy, ring_of = shapely.get_coordinates(rings, return_index=True)
    else:  # without holes a polygon's coordinates are its exterior ring's
        xy, ring_of = shapely.get_coordinates(arr, return_index=True)
        rings = arr
    if not np.isfinite(xy).all():
        raise DegeneratePolygon("polygon", "cannot export a ring with non-finite vertices")
    # One conversion to Python tuples for every ring, then slices (no closing vertex).
    flat = list(map(tuple, xy.tolist()))
    ends = np.cumsum(np.bincount(ring_of, minlength=len(rings))).tolist()
    out: list[Polygon] = []
    r = 0
    for holes_here in n_rings:
        # This polygon owns rings r … r + holes_here, the exterior first.
        start = ends[r - 1] if r else 0
        exterior = flat[start:ends[r] - 1]
        if len(exterior) < 3:
            raise DegeneratePolygon("polygon", f"cannot export a ring of {len(exterior)} vertices")
        holes = [flat[ends[k - 1]:ends[k] - 1] for k in range(r + 1, r + 1 + holes_here)]
        out.append(Polygon.model_construct(exterior=exterior, holes=holes))
        r += 1 + holes_here
    return out


@lru_cache(maxsize=64)
def disc_ring(r: float, quad_segs: int) -> np.ndarray:
    ring = np.asarray(shapely.get_coordinates(shapely.Point(0.0, 0.0).buffer(r, quad_segs=quad_segs)))
    ring.setflags(write=False)
    return ring


def disc(x: float, y: float, r: float, quad_segs: int) -> shapely.Polygon:
    """`shapely.Point(x, y).buffer(r, quad_segs=quad_segs)`, the same polygon vertex for
    vertex (GEOS places each vertex at x + r·cos(a), y + r·sin(a); the ring at the origin
    is cached), four times cheaper: discs are built every cycle."""
    return shapely.polygons(disc_ring(r, quad_segs) + (x, y))


class GeometryMemo:
    """Values computed from shapely geometries, remembered per geometry *object*.

    Shapely geometries are immutable, so a value computed from one (its contract, its
    dilation by r) stays right for as long as the object lives. Entries are keyed by
    id() and checked with a weak reference (an id reused by a new object never hits),
    and dropped when the geometry dies; each geometry keeps its `per_geometry` newest
    keys. Remembered obstacles, map furniture and the map's floor persist from scene to
    scene: their exports and dilations are then computed once, not every cycle.
    """

    def __init__(self, per_geometry: int = 8) -> None:
        self.per_geometry = per_geometry
        self._entries: dict[int, tuple[weakref.ref[Any], dict[Hashable, Any]]] = {}

    def get(self, geom: BaseGeometry, key: Hashable, compute: Callable[[], Any]) -> Any:
        entry = self._entries.get(id(geom))
        if entry is not None and entry[0]() is geom and key in entry[1]:
            return entry[1][key]
        value = compute()
        self.put(geom, key, value)
        return value

    def lookup(self, geom: BaseGeometry, key: Hashable) -> Any | None:
        entry = self._entries.get(id(geom))
        if entry is None or entry[0]() is not geom:
            return None
        return entry[1].get(key)

    def put(self, geom: BaseGeometry, key: Hashable, value: Any) -> None:
        k = id(geom)
        entry = self._entries.get(k)
        if entry is None or entry[0]() is not geom:
            entry = (weakref.ref(geom, functools.partial(self._drop, k)), {})
            self._entries[k] = entry
        values = entry[1]
        values[key] = value
        while len(values) > self.per_geometry:
            del values[next(iter(values))]

    def _drop(self, k: int, ref: weakref.ref[Any]) -> None:
        entry = self._entries.get(k)
        if entry is not None and entry[0] is ref:
            del self._entries[k]

    def __len__(self) -> int:
        return len(self._entries)


#: Contracts of geometries (`cached_contracts`).
_contracts = GeometryMemo(per_geometry=1)


def cached_contracts(polys: list[shapely.Polygon], keep: list[bool] | None = None) -> list[Polygon]:
    """`polygon_contracts`, reusing the contract of a geometry object exported before.
    Only the geometries marked `keep` (those that outlive the scene) are remembered."""
    out: list[Polygon | None] = [_contracts.lookup(p, None) for p in polys]
    miss = [i for i, c in enumerate(out) if c is None]
    if miss:
        for i, c in zip(miss, polygon_contracts([polys[i] for i in miss]), strict=True):
            if keep is None or keep[i]:
                _contracts.put(polys[i], None, c)
            out[i] = c
    return out  # type: ignore[return-value]


def polygons_of(geom: BaseGeometry | None) -> list[shapely.Polygon]:
    """The non-empty polygons of any geometry (lines and points are dropped: no area)."""
    if geom is None or geom.is_empty:
        return []
    if isinstance(geom, shapely.Polygon):
        return [geom]
    if isinstance(geom, shapely.MultiPolygon | shapely.GeometryCollection):
        out: list[shapely.Polygon] = []
        for g in geom.geoms:
            out.extend(polygons_of(g))
        return out
    return []


def region_contract(geom: BaseGeometry | None, min_area: float = 0.0, *, keep: bool = False) -> Polygon | list[Polygon] | None:
    """Region → one Polygon, a list of them, or None when empty. Parts smaller than
    `min_area` are left out: use only for free space (dropping free space is safe).
    `keep`: the region outlives the scene (the map's floor): its export is remembered."""
    parts = [p for p in polygons_of(geom) if p.area > min_area]
    if not parts:
        return None
    out = cached_contracts(parts, [keep] * len(parts)) if keep else polygon_contracts(parts)
    return out[0] if len(out) == 1 else out


def as_region(polys: list[shapely.Polygon]) -> Region:
    if not polys:
        return shapely.Polygon()
    if len(polys) == 1:
        return polys[0]
    return shapely.unary_union(polys)


def checked_polygon(
    coords: np.ndarray | list[tuple[float, float]], what: str, min_area: float, *, grow: bool = True
) -> Region:
    """Build a polygon from vertices, repairing self-intersection; raise DegeneratePolygon
    when a vertex is not finite, the area is below `min_area`, or repair fails."""
    arr = np.asarray(coords, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < 3 or arr.shape[1] != 2:
        raise DegeneratePolygon(what, f"needs at least 3 (x, y) vertices, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DegeneratePolygon(what, "a vertex is NaN or infinite")
    return checked_region(shapely.Polygon(arr), what, min_area, grow=grow)


def checked_region(poly: BaseGeometry, what: str, min_area: float, *, grow: bool = True) -> Region:
    """Validate (and repair) a polygon.

    A self-intersecting ring (bow-tie) is repaired with make_valid. With `grow` (obstacles,
    hazards: growing is the conservative side) a repair that falls apart into pieces is
    replaced by their convex hull, so the result is one Polygon; without it (free space)
    the pieces are kept as a MultiPolygon and nothing is added.
    """
    if not isinstance(poly, shapely.Polygon | shapely.MultiPolygon):
        raise DegeneratePolygon(what, f"expected a polygon, got {poly.geom_type}")
    if not poly.is_valid:
        parts = polygons_of(shapely.make_valid(poly))
        if not parts:
            raise DegeneratePolygon(what, "self-intersecting and has no area after repair")
        merged = shapely.unary_union(parts)
        if grow and not isinstance(merged, shapely.Polygon):
            merged = merged.convex_hull
        if not merged.is_valid or not isinstance(merged, shapely.Polygon | shapely.MultiPolygon):
            raise DegeneratePolygon(what, "still invalid after repair")
        poly = merged
    area = poly.area
    if not math.isfinite(area) or area <= min_area:
        raise DegeneratePolygon(what, f"area {area:.3g} m² is not above the minimum {min_area:.3g} m²")
    return poly
