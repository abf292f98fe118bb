"""Image-space detections and regions → metric floor sets in the world frame.

Obstacles (ground-contact assumption): the two bottom corners of a detection's box are
the points where the object meets the floor; projected through H_fp they give the near
edge of the footprint (its width). The depth is not observable from one frame and comes
from the class prior: the near edge is extruded away from the camera by `depth_m`.
A box cut off by the image bottom stands partly in the camera's blind zone, so its near
edge is also pulled toward the camera by `truncation_extension_m`; a near edge narrower
than the class's typical minimum (partial occlusion) is widened to it. The footprint is
built in the body frame of the camera robot and moved to the world with the camera
robot's pose at frame time (FrameRef.camera_pose, DESIGN rule 5).

Regions (traversable floor, hazards): the image polygon is undistorted, clipped to the
part of the image that sees the floor (below the horizon, within range), mapped through
H_fp (a homography maps segments that do not cross the horizon to segments) and moved
to the world frame.

Nothing is dropped silently: every item that is not projected, or is only partly
projected, yields an ItemRejection with a machine-readable reason; `fatal` ones make
the conversion inconsistent (the caller raises GeometryRejection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np
import shapely
from pydantic import BaseModel, ConfigDict, Field
from shapely import affinity

from contracts.pipeline import ImageRegion, Pose, SceneObject
from shared.geometry.camera import CameraModel
from shared.geometry.polygons import DegeneratePolygon, Region, checked_region, polygons_of
from shared.geometry.priors import ClassPrior, ClassPriors
from shared.geometry.reprojection import ReprojectionSettings, reprojection_error_m

ItemKind = Literal["object", "floor", "hazard", "goal"]


class ProjectionSettings(BaseModel):
    """How image items become floor sets."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    priors: ClassPriors = Field(default_factory=lambda: ClassPriors())
    reprojection: ReprojectionSettings = Field(default_factory=lambda: ReprojectionSettings())
    #: A box edge this close to the image border counts as cut off by it, pixels.
    truncation_margin_px: float = Field(default=2.0, ge=0.0)
    #: Pull of the near edge toward the camera for a box cut off by the image bottom, m.
    truncation_extension_m: float = Field(default=0.3, ge=0.0)
    #: Rows this close to the horizon are treated as above it (ray too shallow), pixels.
    horizon_margin_px: float = Field(default=1.0, ge=0.0)
    #: Smallest footprint / region area accepted, m².
    min_polygon_area_m2: float = Field(default=1e-4, ge=0.0)
    #: Largest footprint area accepted, m² (larger is inconsistent).
    max_footprint_area_m2: float = Field(default=40.0, gt=0.0)
    #: Smallest image polygon area accepted, px².
    min_image_area_px2: float = Field(default=1.0, ge=0.0)


@dataclass(frozen=True)
class ItemRejection:
    """One scene item not (fully) used, and why. Counted by the caller, never hidden."""

    kind: ItemKind
    index: int
    label: str
    reason: str
    detail: str
    #: True when the item makes the whole conversion inconsistent.
    fatal: bool = False


@dataclass(frozen=True)
class ProjectedObstacle:
    index: int
    label: str
    #: Canonical class from the prior table.
    cls: str
    prior: ClassPrior
    footprint: shapely.Polygon  # world frame
    near_edge: np.ndarray  # (2, 2) world frame, as measured (before widening)
    width_m: float  # measured near-edge width
    confidence: float | None
    reprojection_error_m: float
    #: Nearest footprint distance from the camera robot at frame time, m.
    range_m: float
    #: Farthest footprint vertex from the camera robot at frame time (heading lever arm), m.
    lever_arm_m: float
    truncated: bool
    #: Why the floor contact could not be measured, when the footprint is the viewing
    #: rays' floor trace (`_place_along_rays`); None for a measured footprint.
    placed_along_rays: str | None = None


@dataclass(frozen=True)
class ProjectedRegion:
    index: int
    label: str
    region: Region  # world frame
    #: The clipped image polygon it came from, ideal pixels.
    image: Region
    confidence: float | None
    #: Farthest vertex from the camera robot at frame time, m.
    lever_arm_m: float


@dataclass
class ProjectionResult:
    obstacles: list[ProjectedObstacle] = field(default_factory=list)
    floor: list[ProjectedRegion] = field(default_factory=list)
    hazards: list[ProjectedRegion] = field(default_factory=list)
    rejections: list[ItemRejection] = field(default_factory=list)


def pose_tuple(p: Pose) -> tuple[float, float, float]:
    return (p.x, p.y, p.theta)


def body_to_world_geom(geom: shapely.geometry.base.BaseGeometry, pose: Pose) -> shapely.geometry.base.BaseGeometry:
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return affinity.affine_transform(geom, [c, -s, s, c, pose.x, pose.y])


def world_to_body_geom(geom: shapely.geometry.base.BaseGeometry, pose: Pose) -> shapely.geometry.base.BaseGeometry:
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return affinity.affine_transform(geom, [c, s, -s, c, -(c * pose.x + s * pose.y), s * pose.x - c * pose.y])


def _horizon_value(model: CameraModel, uv_ideal: np.ndarray) -> np.ndarray:
    a, b, c = model.horizon_line
    return uv_ideal[:, 0] * a + uv_ideal[:, 1] * b + c


# -- obstacles --------------------------------------------------------------------------


def _confidence(cls: str, said: float | None) -> float | None:
    # An unrecognised obstacle carries maximum perception uncertainty whatever the model
    # claimed: a confident "unknown" is still unknown (DESIGN rule 10).
    return None if cls == "unknown" else said


def project_object(
    model: CameraModel, obj: SceneObject, index: int, camera_pose: Pose, s: ProjectionSettings
) -> ProjectedObstacle | ItemRejection:
    """Footprint of one detection (see the module docstring), or why there is none."""
    return project_objects(model, [obj], camera_pose, s, first_index=index)[0]


def project_objects(
    model: CameraModel, objects: list[SceneObject], camera_pose: Pose, s: ProjectionSettings, *, first_index: int = 0
) -> list[ProjectedObstacle | ItemRejection]:
    """Footprints of a frame's detections, one result per detection, in order.

    The pixel work (undistortion, horizon test, floor projection, reprojection bounds)
    is done for all detections at once.
    """
    n = len(objects)
    if n == 0:
        return []
    cal = model.calibration
    boxes = np.array([o.box for o in objects], dtype=float).reshape(n, 4)
    finite = cast(np.ndarray, np.isfinite(boxes).all(axis=1))
    safe = np.where(finite[:, None], boxes, 0.0)
    v_contact = np.minimum(safe[:, 3], cal.height - 0.5)  # a box may extend past the last row
    contact = np.stack([np.column_stack([safe[:, 0], v_contact]), np.column_stack([safe[:, 2], v_contact])], axis=1)
    flat = contact.reshape(-1, 2)
    ideal = model.undistort_pixels(flat)
    above = cast(np.ndarray, (_horizon_value(model, ideal) <= s.horizon_margin_px).reshape(n, 2).any(axis=1))
    pts_flat, ok_flat = model.ideal_pixels_to_floor_body(ideal)
    pts = pts_flat.reshape(n, 2, 2)
    ok = cast(np.ndarray, ok_flat.reshape(n, 2).all(axis=1))
    err = reprojection_error_m(model, flat, s.reprojection).reshape(n, 2).max(axis=1)
    pose = pose_tuple(camera_pose)
    c, sn = math.cos(pose[2]), math.sin(pose[2])
    cam_x, cam_y = float(model.t_body_cam[0]), float(model.t_body_cam[1])
    fwd = model.forward_axis_body
    m = s.truncation_margin_px
    here = shapely.points(camera_pose.x, camera_pose.y)
    out: list[ProjectedObstacle | ItemRejection | None] = []
    pending: list[tuple[int, list[tuple[float, float]], dict[str, Any]]] = []
    # Python scalars for the per-detection loop (numpy scalar indexing is slow).
    finite_k, above_k, ok_k, err_k, pts_k = finite.tolist(), above.tolist(), ok.tolist(), err.tolist(), pts.tolist()
    classes: dict[str, tuple[str, ClassPrior]] = {}
    for k, obj in enumerate(objects):
        index = first_index + k
        label = obj.label

        def reject(reason: str, detail: str, fatal: bool = False, index: int = index, label: str = label) -> ItemRejection:
            return ItemRejection("object", index, label, reason, detail, fatal)

        u0, v0, u1, v1 = obj.box
        if not finite_k[k]:
            out.append(reject("degenerate_polygon", f"box {obj.box} is not finite", fatal=True))
            continue
        if label not in classes:
            classes[label] = s.priors.lookup(label)
        cls, prior = classes[label]
        e = err_k[k]
        why = None
        if above_k[k]:
            why = ("above_horizon", f"bottom edge v={v1:.1f} is at or above the horizon (v≈{model.horizon_v((u0 + u1) / 2):.1f})")
        elif not ok_k[k]:
            why = ("beyond_max_range", f"bottom edge meets the floor beyond {cal.max_range_m} m")
        elif not math.isfinite(e):
            why = ("beyond_max_range", "pixel uncertainty reaches the horizon: no bounded error")
        hidden_row = None
        if why is None:
            # A bottom edge resting on detections placed on the floor (a person's feet
            # behind a low crate) is where the view is cut, not the floor contact: the base
            # is hidden behind them and may be anywhere from their contact outward (red-team
            # F1: placed at its bottom edge the person landed 1.5 m too far).
            hidden_row = _occluder_row(k, boxes, finite, ok & ~above, s)
            if hidden_row is not None:
                why = ("base_occluded", f"bottom edge v={v1:.1f} rests on detections placed on the floor "
                                        f"(lowest contact row {hidden_row:.1f}): its floor contact is hidden")
        if why is not None:
            # Never dropped (DESIGN rule 10): where the floor contact cannot be measured
            # the object may stand anywhere along its viewing rays.
            out.append(_place_along_rays(
                model, obj, index, cls, prior, camera_pose, s, why,
                occluder_row=hidden_row if hidden_row is not None else _occluder_row(k, boxes, finite, ok & ~above, s),
                base_hidden=hidden_row is not None))
            continue
        cut_bottom = v1 >= cal.height - m
        cut_side = u0 <= m or u1 >= cal.width - m
        # Image left is body +y: the first contact point is the left one.
        (ax, ay), (bx, by) = pts_k[k]
        width = math.hypot(bx - ax, by - ay)
        lo, hi = prior.plausible_width_m
        if width > hi:
            out.append(reject(
                "footprint_implausible",
                f"{cls} near edge {width:.2f} m is outside the plausible width [{lo}, {hi}] m",
                fatal=True,
            ))
            continue
        # Narrower than plausible is what partial occlusion looks like (a cabinet behind a
        # chair): not a projection error. The footprint is widened to the class's typical
        # width below (enlarging is conservative); only an implausibly wide one is fatal.
        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
        dx, dy = mx - cam_x, my - cam_y
        dn = math.hypot(dx, dy)
        dx, dy = (dx / dn, dy / dn) if dn > 1e-9 else (float(fwd[0]), float(fwd[1]))
        ex, ey = ((bx - ax) / width, (by - ay) / width) if width > 1e-9 else (-dy, dx)
        half = 0.5 * max(width, prior.typical_width_m[0])
        near = s.truncation_extension_m if cut_bottom else 0.0
        far = prior.depth_m
        quad = (
            (mx - half * ex - near * dx, my - half * ey - near * dy),
            (mx + half * ex - near * dx, my + half * ey - near * dy),
            (mx + half * ex + far * dx, my + half * ey + far * dy),
            (mx - half * ex + far * dx, my - half * ey + far * dy),
        )
        # The quad is a parallelogram with sides 2·half·e and (near + far)·d.
        area = 2.0 * half * (near + far) * abs(ex * dy - ey * dx)
        if not (s.min_polygon_area_m2 < area <= s.max_footprint_area_m2):
            out.append(reject(
                "degenerate_polygon" if area <= s.max_footprint_area_m2 else "footprint_implausible",
                f"footprint area {area:.3g} m² outside ({s.min_polygon_area_m2}, {s.max_footprint_area_m2}]",
                fatal=True,
            ))
            continue
        world = [(pose[0] + c * x - sn * y, pose[1] + sn * x + c * y) for x, y in quad]
        lever = max(math.hypot(x - camera_pose.x, y - camera_pose.y) for x, y in world)
        near_edge = np.array([[pose[0] + c * ax - sn * ay, pose[1] + sn * ax + c * ay],
                              [pose[0] + c * bx - sn * by, pose[1] + sn * bx + c * by]])
        pending.append((len(out), world, dict(
            index=index, label=label, cls=cls, prior=prior, near_edge=near_edge,
            width_m=width, confidence=_confidence(cls, obj.confidence), reprojection_error_m=e,
            lever_arm_m=lever, truncated=bool(cut_bottom or cut_side),
        )))
        out.append(None)  # filled below, once every footprint polygon is built
    if pending:
        # All footprints in one shapely call (their range to the camera robot in another).
        polys = shapely.polygons(np.array([w for _, w, _ in pending], dtype=float))
        ranges = shapely.distance(polys, here).tolist()
        for (slot, _, kw), poly, rng in zip(pending, polys.tolist(), ranges, strict=True):
            out[slot] = ProjectedObstacle(footprint=poly, range_m=float(rng), **kw)
    return cast(list[ProjectedObstacle | ItemRejection], out)


def _occluder_row(k: int, boxes: np.ndarray, finite: np.ndarray, placed: np.ndarray, s: ProjectionSettings) -> float | None:
    """Lowest floor-contact row of the detections that hide detection k's base, or None.

    Detection k's visible part ends at its bottom edge v1. Where another detection's box
    starts at or above v1 (within the pixel uncertainty) and reaches below it, the pixels
    under k belong to that object: were k's base nearer than that object's base, k would
    stand in front of it and be seen over those pixels. So k's base is no nearer than the
    occluders' floor contact. Only occluders placed on the floor count, and only when
    together they span all of k's columns (elsewhere nothing hides the base: whole rays).
    """
    u0, _, u1, v1 = boxes[k]
    tol = s.reprojection.delta_px
    spans = []
    rows = []
    for j in range(len(boxes)):
        if j == k or not finite[j] or not placed[j]:
            continue
        a0, b0, a1, b1 = boxes[j]
        if b0 <= v1 + tol and b1 > v1 and a1 > u0 and a0 < u1:
            spans.append((max(a0, u0), min(a1, u1)))
            rows.append(b1)
    if not spans:
        return None
    reach = u0
    for a, b in sorted(spans):
        if a > reach + 1.0:
            return None
        reach = max(reach, b)
    return float(max(rows)) if reach >= u1 - 1.0 else None


def _place_along_rays(
    model: CameraModel, obj: SceneObject, index: int, cls: str, prior: ClassPrior, camera_pose: Pose,
    s: ProjectionSettings, why: tuple[str, str], occluder_row: float | None = None, base_hidden: bool = False,
) -> ProjectedObstacle | ItemRejection:
    """Conservative footprint of a detection whose floor contact cannot be placed.

    The box's columns are the viewing rays the object lies on; their floor trace within
    the projection range (below the horizon, up to `max_range_m`) is where it may stand:
    - bottom edge above the horizon by more than the pixel uncertainty: the whole trace
      (it does not stand on the floor in view; nothing is known about its range), unless
      its bottom edge rests on detections placed on the floor that span all its columns
      (`occluder_row`, see `_occluder_row`): its base is hidden behind them, so no nearer
      than their floor contact, and the trace starts there;
    - bottom edge below the horizon but resting on such detections (`base_hidden`: its
      bottom edge is where the view is cut, not its floor contact): the same trace from
      their floor contact outward;
    - otherwise (a floor contact beyond range, at the horizon, or with no bounded error):
      the trace from the nearest floor point its bottom row allows (row + the pixel
      uncertainty) outward, or, when even that is beyond range, the last `depth_m` of the
      trace before the range limit.
    The footprint is the convex hull of that trace, so the obstacle blocks its direction;
    it carries maximum perception uncertainty. The placement is recorded
    (`placed_along_rays:<why>`, not fatal) by the caller. When no such trace exists the
    scene is refused (`unplaceable_obstacle`).
    """
    reason, detail = why
    cal = model.calibration
    u0, _, u1, v1 = obj.box
    clip = model.floor_clip_region_ideal(s.horizon_margin_px)

    def trace(v_low: float) -> list[shapely.Polygon]:
        cols = np.array([[u0, 0.0], [u1, 0.0], [u1, v_low], [u0, v_low]], dtype=float)
        strip = shapely.Polygon(model.undistort_pixels(cols))
        if not strip.is_valid:
            strip = strip.convex_hull
        clipped = strip.intersection(clip)
        return _floor_parts(model, clipped, s) if not clipped.is_empty else []

    delta = s.reprojection.delta_px
    # A bottom edge within the pixel uncertainty of the horizon is a far floor contact,
    # not an object floating above the floor.
    clearly_above = not (v1 + delta > model.horizon_v((u0 + u1) / 2) + s.horizon_margin_px)
    if occluder_row is not None and (clearly_above or base_hidden):
        parts = trace(min(float(cal.height), occluder_row + delta)) or trace(float(cal.height))
    elif not clearly_above:
        parts = trace(min(float(cal.height), v1 + delta))
        if not parts:
            far = shapely.unary_union(trace(float(cal.height)))
            f = model.forward_axis_body
            lim = float(f @ model.t_body_cam[:2]) + cal.max_range_m
            n, big, lo = np.array([-f[1], f[0]]), 4.0 * cal.max_range_m, lim - prior.depth_m
            band = shapely.Polygon([tuple(lo * f - big * n), tuple(lim * f - big * n), tuple(lim * f + big * n),
                                    tuple(lo * f + big * n)])
            parts = [p for p in polygons_of(far.intersection(band)) if p.area > s.min_polygon_area_m2]
    else:
        parts = trace(float(cal.height))
    if not parts:
        return ItemRejection("object", index, obj.label, "unplaceable_obstacle",
                             f"{detail}; its viewing rays meet no floor within range", True)
    hull = shapely.unary_union(parts).convex_hull
    world = cast(shapely.Polygon, body_to_world_geom(hull, camera_pose))
    here = shapely.points(camera_pose.x, camera_pose.y)
    coords = shapely.get_coordinates(world)
    lever = float(np.hypot(coords[:, 0] - camera_pose.x, coords[:, 1] - camera_pose.y).max())
    return ProjectedObstacle(
        index=index, label=obj.label, cls=cls, prior=prior, footprint=world, near_edge=coords[:2].copy(),
        width_m=0.0, confidence=None, reprojection_error_m=0.0, range_m=float(shapely.distance(world, here)),
        lever_arm_m=lever, truncated=False, placed_along_rays=reason,
    )


# -- regions ----------------------------------------------------------------------------


def _floor_parts(model: CameraModel, image_region: shapely.geometry.base.BaseGeometry, s: ProjectionSettings) -> list[shapely.Polygon]:
    """An ideal-pixel region projected onto the visible floor (body frame), in parts large
    enough to count."""
    body = shapely.transform(image_region, model.ideal_to_floor_body_unchecked)
    if not body.is_valid:
        body = shapely.make_valid(body)
    vis = model.visible_floor_body  # (prepared)
    if not vis.contains(body):
        body = body.intersection(vis)
    return [p for p in polygons_of(body) if p.area > s.min_polygon_area_m2]


def project_region(
    model: CameraModel, region: ImageRegion, index: int, kind: ItemKind, camera_pose: Pose, s: ProjectionSettings
) -> tuple[ProjectedRegion | None, list[ItemRejection]]:
    """Floor set of one image region; partial clipping is reported, not hidden."""
    label = region.label
    out: list[ItemRejection] = []
    verts = np.asarray(region.polygon, dtype=float)
    if not np.all(np.isfinite(verts)):
        return None, [ItemRejection(kind, index, label, "degenerate_polygon", "a vertex is not finite", True)]
    ideal = model.undistort_pixels(verts)
    try:
        img = checked_region(shapely.Polygon(ideal), f"{kind}[{index}]", s.min_image_area_px2, grow=(kind == "hazard"))
    except DegeneratePolygon as exc:
        return None, [ItemRejection(kind, index, label, "degenerate_polygon", str(exc), True)]
    hv = _horizon_value(model, ideal)
    above = int(np.count_nonzero(hv <= s.horizon_margin_px))
    clip = model.floor_clip_region_ideal(s.horizon_margin_px)
    # A floor region that cannot be placed is only less free space; a hazard that cannot
    # be placed is a place a robot must not enter that geometry cannot locate: the scene
    # is refused (fatal), never carried on without it.
    hazard = kind == "hazard"
    if above == len(verts):
        return None, [ItemRejection(kind, index, label, "unplaceable_hazard" if hazard else "above_horizon",
                                    "every vertex is at or above the horizon", hazard)]
    inside = clip.contains(img)  # (clip is prepared; inside, nothing is clipped)
    clipped = img if inside else img.intersection(clip)
    if clipped.is_empty or clipped.area <= s.min_image_area_px2:
        return None, [ItemRejection(kind, index, label, "unplaceable_hazard" if hazard else "beyond_max_range",
                                    "no part lies within the projection range", hazard)]
    removed = img.intersection(model.image_region_ideal).difference(clip) if hazard and not inside else None
    if removed is not None and not removed.is_empty and removed.area > s.min_image_area_px2:
        # Only floor and goal items may be clipped. The part of a hazard that cannot be
        # projected (above the horizon, beyond range) lies somewhere along its viewing
        # rays, no nearer than the hazard's nearest row: add that floor trace within range.
        u_lo, _, u_hi, _ = removed.bounds
        rays = shapely.box(u_lo, -1e6, u_hi, img.bounds[3]).intersection(clip)
        clipped = clipped.union(rays)
        why = "above_horizon" if above else "beyond_max_range"
        out.append(ItemRejection(kind, index, label, f"placed_along_rays:{why}",
                                 "the unprojectable part spans its viewing rays within range"))
    elif above:
        out.append(ItemRejection(kind, index, label, "above_horizon_clipped", f"{above} of {len(verts)} vertices above the horizon were clipped"))
    elif clipped.area < img.area * (1.0 - 1e-9) - 1e-6:
        out.append(ItemRejection(kind, index, label, "beyond_max_range_clipped", "the part beyond the projection range or image was clipped"))

    parts = _floor_parts(model, clipped, s)
    if not parts:
        out.append(ItemRejection(kind, index, label, "unplaceable_hazard" if hazard else "beyond_max_range",
                                 "no floor area within the projection range", hazard))
        return None, out
    body_region: Region = parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)
    world = body_to_world_geom(body_region, camera_pose)
    coords = shapely.get_coordinates(world)
    lever = float(np.hypot(coords[:, 0] - camera_pose.x, coords[:, 1] - camera_pose.y).max())
    return ProjectedRegion(index, label, world, clipped, region.confidence, lever), out


def project_not_floor(
    model: CameraModel, floor: list[ProjectedRegion], camera_pose: Pose, s: ProjectionSettings
) -> tuple[Region, float]:
    """World-frame floor area the camera sees but did not label traversable, and its
    farthest point from the camera robot (lever arm for the transfer uncertainty).

    Computed in ideal pixels, where the visible area and the labelled polygons share
    their edges exactly, then projected; sliver parts under one pixel wide (below the
    VLM's resolution) are dropped before projection.
    """
    clip = model.floor_clip_region_ideal(s.horizon_margin_px)
    labelled = (floor[0].image if len(floor) == 1 else shapely.unary_union([f.image for f in floor])) if floor else shapely.Polygon()
    rest = clip.difference(labelled)
    if rest.is_empty:
        return shapely.Polygon(), 0.0
    # Slivers left where a labelled edge runs along the view's edge: a part whose area
    # over perimeter is under half a pixel is under one pixel wide.
    pieces = np.array(polygons_of(rest), dtype=object)
    pieces = pieces[shapely.area(pieces) >= 0.5 * shapely.length(pieces)] if len(pieces) else pieces
    if len(pieces) == 0:
        return shapely.Polygon(), 0.0
    rest = pieces[0] if len(pieces) == 1 else shapely.MultiPolygon(list(pieces))
    parts = _floor_parts(model, rest, s)
    if not parts:
        return shapely.Polygon(), 0.0
    world = body_to_world_geom(parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts), camera_pose)
    coords = shapely.get_coordinates(world)
    lever = float(np.hypot(coords[:, 0] - camera_pose.x, coords[:, 1] - camera_pose.y).max())
    return world, lever


def project_scene_items(
    model: CameraModel,
    objects: list[SceneObject],
    floor: list[ImageRegion],
    hazards: list[ImageRegion],
    camera_pose: Pose,
    s: ProjectionSettings,
) -> ProjectionResult:
    """Project every object and region of one frame; collect rejections (and record every
    obstacle placed along its viewing rays)."""
    res = ProjectionResult()
    for r in project_objects(model, objects, camera_pose, s):
        if isinstance(r, ItemRejection):
            res.rejections.append(r)
        else:
            res.obstacles.append(r)
            if r.placed_along_rays is not None:
                res.rejections.append(ItemRejection("object", r.index, r.label, f"placed_along_rays:{r.placed_along_rays}",
                                                    "floor contact not measurable: the footprint spans its viewing rays within range"))
    for kind, items, sink in (("floor", floor, res.floor), ("hazard", hazards, res.hazards)):
        for i, reg in enumerate(items):
            pr, rej = project_region(model, reg, i, kind, camera_pose, s)  # type: ignore[arg-type]
            res.rejections.extend(rej)
            if pr is not None:
                sink.append(pr)
    return res
