"""Traversable free space and each robot's safe corridor C_safe (centre-point space).

    free = base − hazards − footprints − (visible floor − floor seen)      (world frame)
    C_safe(robot) = free ⊖ B(r_robot)                                        (inner approx.)

`base` is the map workspace when one is configured, else the union of the projected
traversable-floor regions (paper: "derived from the union of traversable-floor regions
… reduced by the robot footprint"). Inside the camera's visible floor area, floor that
perception did not label traversable is removed when the scene labels any floor: the
camera said "not floor here". Free space only ever shrinks here, and the erosion is an
inner approximation, so every corridor point has the robot's circumscribed disc free.
The result may be non-convex, with holes, or split into parts.
"""

from __future__ import annotations

import shapely
from shapely.geometry.base import BaseGeometry

from shared.geometry.inflation import QUAD_SEGS, erode_polygon


def free_space(
    base: BaseGeometry,
    *,
    hazards: list[BaseGeometry] = (),  # type: ignore[assignment]
    footprints: list[BaseGeometry] = (),  # type: ignore[assignment]
) -> BaseGeometry:
    """Free space before erosion: base minus every hazard (including perceived
    not-floor, see projection.project_not_floor) and every obstacle footprint."""
    removed = [g for g in (*hazards, *footprints) if not g.is_empty]
    if not removed:
        return base
    # Most footprints and hazards do not overlap: GEOS's disjoint-subset union unions
    # only the groups that do (the same set as unary_union, about three times faster).
    blocked = removed[0] if len(removed) == 1 else shapely.disjoint_subset_union_all(removed)
    return base.difference(blocked)


def robot_corridor(free: BaseGeometry, r_robot: float, quad_segs: int = QUAD_SEGS) -> BaseGeometry:
    """C_safe for a robot of circumscribed radius r_robot (inner approximation)."""
    return erode_polygon(free, r_robot, quad_segs)
