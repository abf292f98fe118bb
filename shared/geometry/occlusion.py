"""Occlusion shadows: the floor an object hides from a camera's eye, as convex hulls.

Pure geometry (numpy, shapely); used by the world model (observed-free floor), the fusion
of static sightings (what a frame could see) and person tracking (what was in view). It
lives apart from all three so that none of them imports another for it.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

EMPTY = shapely.Polygon()

__all__ = ["occlusion_shadow", "occlusion_shadows"]


def occlusion_shadow(footprint: BaseGeometry, eye: tuple[float, float], reach_m: float) -> BaseGeometry:
    """Floor hidden behind `footprint` as seen from `eye`: the footprint swept away from
    the eye out to `reach_m` (hull of each vertex and its far image along the ray).
    Sound for convex footprints (the shadow of a convex set is this hull's part behind
    it); footprints here are convex (box bottoms widened by class priors)."""
    return occlusion_shadows([footprint], eye, reach_m)[0]


def occlusion_shadows(footprints: list[BaseGeometry], eye: tuple[float, float], reach_m: float) -> list[BaseGeometry]:
    """`occlusion_shadow` of every footprint, in one vectorised pass (same points, same
    order per hull, so the same polygons)."""
    if not footprints:
        return []
    pts, which = shapely.get_coordinates(np.asarray(footprints, dtype=object), return_index=True)
    out: list[BaseGeometry] = [EMPTY] * len(footprints)
    if len(pts) == 0:
        return out
    e = np.asarray(eye, dtype=float)
    d = pts - e
    n = np.hypot(d[:, 0], d[:, 1])
    n = np.where(n < 1e-9, 1e-9, n)
    far = e + d / n[:, None] * (n[:, None] + reach_m)
    # Per footprint: its vertices, then their far images (the order of the old vstack).
    # get_coordinates lists each footprint's vertices together, footprint after footprint.
    counts = np.bincount(which, minlength=len(footprints))
    first = np.cumsum(counts) - counts
    dst = np.arange(len(pts)) + first[which]
    coords = np.empty((2 * len(pts), 2))
    coords[dst] = pts
    coords[dst + counts[which]] = far
    present = np.flatnonzero(counts)  # empty footprints have no vertices
    dense = np.repeat(np.arange(len(present)), 2 * counts[present])
    # (A linestring through the points has the same hull as their multipoint, and
    # builds five times faster.)
    hulls = shapely.convex_hull(shapely.linestrings(coords, indices=dense))
    for k, h in zip(present.tolist(), hulls.tolist(), strict=True):
        out[k] = h
    return out
