"""Conversion between `contracts.Polygon` and shapely geometry, and polygon validity.

Conventions: world or body frame as stated by the caller, metres; contracts.Polygon
rings carry no closing vertex. A "region" here is a shapely Polygon or MultiPolygon.
"""

from __future__ import annotations

import math
from typing import TypeAlias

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


def polygon_contract(poly: shapely.Polygon) -> Polygon:
    """One valid shapely Polygon → contracts.Polygon (no closing vertex).

    Built without re-validation: the rings come from a valid polygon as finite floats,
    which is everything the contract checks (≥ 3 exterior vertices), and this runs for
    every set of every cycle.
    """
    ext = shapely.get_coordinates(shapely.get_exterior_ring(poly))[:-1]
    if len(ext) < 3 or not np.isfinite(ext).all():
        raise DegeneratePolygon("polygon", f"cannot export a ring of {len(ext)} vertices")
    holes: list[list[tuple[float, float]]] = []
    n_holes = int(shapely.get_num_interior_rings(poly))
    for k in range(n_holes):
        ring = shapely.get_coordinates(shapely.get_interior_ring(poly, k))[:-1]
        holes.append(list(map(tuple, ring.tolist())))
    return Polygon.model_construct(exterior=list(map(tuple, ext.tolist())), holes=holes)


def polygon_contracts(polys: list[shapely.Polygon]) -> list[Polygon]:
    """`polygon_contract` for many polygons in one vectorised coordinate pass (the
    inflated sets of every robot are exported every cycle)."""
    if not polys:
        return []
    arr = np.asarray(polys, dtype=object)
    if (shapely.get_num_interior_rings(arr) > 0).any():
        return [polygon_contract(p) for p in polys]
    xy, which = shapely.get_coordinates(shapely.get_exterior_ring(arr), return_index=True)
    if not np.isfinite(xy).all():
        raise DegeneratePolygon("polygon", "cannot export a ring with non-finite vertices")
    cuts = np.flatnonzero(np.diff(which)) + 1
    out = []
    for ring in np.split(xy, cuts):
        ext = ring[:-1]
        if len(ext) < 3:
            raise DegeneratePolygon("polygon", f"cannot export a ring of {len(ext)} vertices")
        out.append(Polygon.model_construct(exterior=list(map(tuple, ext.tolist())), holes=[]))
    return out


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


def region_contract(geom: BaseGeometry | None, min_area: float = 0.0) -> Polygon | list[Polygon] | None:
    """Region → one Polygon, a list of them, or None when empty. Parts smaller than
    `min_area` are left out: use only for free space (dropping free space is safe)."""
    parts = [p for p in polygons_of(geom) if p.area > min_area]
    if not parts:
        return None
    if len(parts) == 1:
        return polygon_contract(parts[0])
    return [polygon_contract(p) for p in parts]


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
