"""Gate 3 entry point: SceneInterpretation → GeometricScene (paper eq. 5), or a refusal.

    G_k = Φ(S_k, T_cam, K, H_fp, x_robot) = {O_k, O⁺_k, C_safe,k, G_goal,k, π_k}

`convert` is pure (no I/O, no clock: `now` is passed in). It never returns a partly
consistent scene: the geometric-consistency gate raises GeometryRejection with a
machine-readable reason, which the geometry service turns into HOLD. Items that are
legitimately unusable (a region above the horizon, a detection beyond the projection
range, a team robot seen by the camera) are reported as ItemRejection records by
`convert_with_report` so the caller can count them; nothing is dropped silently.

Reasons raised (GeometryRejection.reason):
    missing_pose            a robot to constrain has no current pose
    scene_expired           now − t_observed > scene expiry
    scene_from_future       t_observed > now + clock tolerance
    calibration_mismatch    the frame's camera id or size differs from the calibration
    footprint_implausible   a projected near edge outside the class's plausible width
                            or a footprint area above the limit
    degenerate_polygon      NaN vertex, zero area, or invalid after repair
    above_horizon_only      no map workspace, and every floor region is above the horizon
    no_floor_and_no_map     no map workspace and no traversable floor in the scene
    corridor_excludes_robot a robot's current position is outside its own corridor
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import shapely
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry.base import BaseGeometry

from contracts.pipeline import (
    GeometricScene,
    InflationTerms,
    LatencyTrace,
    Obstacle,
    Polygon,
    Pose,
    RobotConstraints,
    SceneInterpretation,
)
from shared.geometry.camera import CameraCalibration, CameraModel
from shared.geometry.corridor import free_space, robot_corridor
from shared.geometry.goal import candidate_paths, goal_from_cue, goal_from_map
from shared.geometry.inflation import (
    InflationSettings,
    erode_polygon,
    inflate_polygon,
    inflate_polygons,
    inflation_terms,
    offset_factor,
    transfer_radius,
)
from shared.geometry.polygons import (
    DegeneratePolygon,
    as_region,
    checked_region,
    polygon_contract,
    polygon_contracts,
    polygons_of,
    region_contract,
    to_shapely,
)
from shared.geometry.projection import (
    ItemRejection,
    ProjectedObstacle,
    ProjectionResult,
    ProjectionSettings,
    project_not_floor,
    project_scene_items,
)
from shared.limits import at_least, at_most

Point = tuple[float, float]


class GeometryRejection(Exception):
    """Gate 3 refused the scene. `reason` is machine-readable; `robots` names the robots
    the refusal is about (empty: all of them)."""

    def __init__(
        self, reason: str, detail: str, *, robots: tuple[str, ...] = (), rejections: tuple[ItemRejection, ...] = ()
    ) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
        self.robots = robots
        self.rejections = rejections


class RobotGeometrySpec(BaseModel):
    """What gate 3 needs to know about one robot."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    robot_id: str
    #: Circumscribed radius of the robot's footprint, m.
    r_robot: float = Field(gt=0.0)
    #: Largest speed the robot may be commanded, m/s (for r_delay).
    v_max: float = Field(ge=0.0)
    #: The robot's own navigation goal (world frame). Its candidate path leads there;
    #: without one it leads to the scene's goal region.
    goal: Point | None = None


class MapPrior(BaseModel):
    """The configured static scene, world frame."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    workspace: Polygon | None = None
    #: Known static obstacles (label, footprint).
    obstacles: list[tuple[str, Polygon]] = Field(default_factory=list)
    hazards: list[Polygon] = Field(default_factory=list)
    goal: Point | None = None
    goal_radius: float = Field(default=0.3, gt=0.0)


class GeometrySettings(BaseModel):
    """Gate 3 parameters. Defaults from the paper where it gives them, else documented."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Class priors, reprojection pixel uncertainty, plausibility limits, minimum areas.
    projection: ProjectionSettings = Field(default_factory=lambda: ProjectionSettings())
    #: Terms of r_safe (k_sigma, r_margin 0.05 m, delay 0.2 s, pedestrian 1.5 m/s, T 1.5 s).
    inflation: InflationSettings = Field(default_factory=lambda: InflationSettings())
    #: A scene older than this is refused (and `expires_at` = t_observed + this), s.
    scene_expiry_s: float = Field(default=1.5, gt=0.0)
    #: How far in the future a frame stamp may be (clock skew), s.
    clock_tolerance_s: float = Field(default=0.05, ge=0.0)
    #: Radius of a perception goal region (open door, marker), m.
    goal_radius_m: float = Field(default=0.3, gt=0.0)
    #: Grid of the candidate-path search, m, and its largest cell count.
    path_resolution_m: float = Field(default=0.15, gt=0.0)
    path_max_cells: int = Field(default=12_000, ge=100)
    #: Without a map workspace the camera cannot see the floor under and just ahead of
    #: itself. True: that blind zone (hull of the camera robot's footprint disc, at frame
    #: time and now, and the near edge of the visible floor) counts as traversable —
    #: the robot stands there and drove through it. False: only labelled floor counts.
    assume_blind_zone_free: bool = True
    #: With a map workspace: also remove floor the camera sees but did not label as floor
    #: (occlusion shadows behind objects, unlabelled patches). Off by default: the map says
    #: where the floor is, perceived obstacles and hazards are removed on their own, and
    #: shadows eroded by the robot radius close most of a room. Turn it on when the map is
    #: not trusted to mark every non-traversable area.
    carve_unlabelled_floor: bool = False
    #: A detection of class "robot" whose footprint lies this close to a team robot's
    #: current position is that robot (handled by the inter-robot predicate), m.
    robot_association_m: float = Field(default=0.6, ge=0.0)
    #: Free-space parts smaller than this are dropped (dropping free space is safe), m².
    min_free_area_m2: float = Field(default=1e-3, ge=0.0)


@dataclass
class ConversionResult:
    scene: GeometricScene
    rejections: list[ItemRejection] = field(default_factory=list)


@lru_cache(maxsize=16)
def camera_model(calibration: CameraCalibration) -> CameraModel:
    """One CameraModel per calibration (its derived matrices are cached on it)."""
    return CameraModel(calibration)


def convert(
    interp: SceneInterpretation | None,
    *,
    calibration: CameraCalibration,
    robots: dict[str, RobotGeometrySpec],
    poses: dict[str, Pose],
    map_prior: MapPrior,
    settings: GeometrySettings,
    now: float,
    cycle_id: int,
) -> GeometricScene:
    """The geometric scene for this cycle; raises GeometryRejection (→ HOLD)."""
    return convert_with_report(
        interp, calibration=calibration, robots=robots, poses=poses, map_prior=map_prior,
        settings=settings, now=now, cycle_id=cycle_id,
    ).scene


def convert_with_report(
    interp: SceneInterpretation | None,
    *,
    calibration: CameraCalibration,
    robots: dict[str, RobotGeometrySpec],
    poses: dict[str, Pose],
    map_prior: MapPrior,
    settings: GeometrySettings,
    now: float,
    cycle_id: int,
) -> ConversionResult:
    """`convert`, plus the per-item rejections for the caller's counters."""
    missing = tuple(sorted(r for r in robots if r not in poses))
    if missing:
        raise GeometryRejection("missing_pose", f"no current pose for {', '.join(missing)}", robots=missing)
    ps = settings.projection
    inf = settings.inflation
    min_area = ps.min_polygon_area_m2
    model = camera_model(calibration)
    rejections: list[ItemRejection] = []

    frame = interp.frame if interp is not None else None
    if interp is not None and frame is not None:
        observed_at = frame.stamp
        age = now - observed_at
        if not at_most(age, settings.scene_expiry_s):
            raise GeometryRejection("scene_expired", f"scene is {age:.3f} s old (expiry {settings.scene_expiry_s} s)")
        if not at_least(age, -settings.clock_tolerance_s):
            raise GeometryRejection("scene_from_future", f"frame stamp is {-age:.3f} s ahead of now")
        if frame.camera_id != calibration.camera_id or (frame.width, frame.height) != (calibration.width, calibration.height):
            raise GeometryRejection(
                "calibration_mismatch",
                f"frame {frame.camera_id} {frame.width}x{frame.height} vs calibration "
                f"{calibration.camera_id} {calibration.width}x{calibration.height}",
            )
        cam_pose = frame.camera_pose
        proj = project_scene_items(model, interp.scene.objects, interp.scene.floor, interp.scene.hazards, cam_pose, ps)
        rejections.extend(proj.rejections)
        fatal = [r for r in proj.rejections if r.fatal]
        if fatal:
            first = fatal[0]
            raise GeometryRejection(
                first.reason, f"{first.kind}[{first.index}] {first.label!r}: {first.detail}", rejections=tuple(proj.rejections)
            )
    else:
        observed_at = now
        cam_pose = None
        proj = ProjectionResult()

    # -- the map prior (validated like perception: a broken map is inconsistent too) --
    try:
        workspace = checked_region(to_shapely(map_prior.workspace), "map.workspace", min_area, grow=False) if map_prior.workspace else None
        map_obs = [(lab, checked_region(to_shapely(p), f"map.obstacles[{i}]", min_area)) for i, (lab, p) in enumerate(map_prior.obstacles)]
        map_haz = [checked_region(to_shapely(p), f"map.hazards[{i}]", min_area) for i, p in enumerate(map_prior.hazards)]
    except DegeneratePolygon as exc:
        raise GeometryRejection("degenerate_polygon", str(exc)) from exc

    # -- team robots seen by the camera are not obstacles of the scene ----------------
    perceived: list[ProjectedObstacle] = []
    cam_robot = frame.robot_id if frame is not None else None
    for po in proj.obstacles:
        mate = _associated_robot(po, poses, cam_robot, settings.robot_association_m)
        if mate is not None:
            rejections.append(ItemRejection("object", po.index, po.label, "associated_with_robot", f"detection is robot {mate}"))
        else:
            perceived.append(po)

    # -- free space --------------------------------------------------------------------
    hazards = list(map_haz)
    floor_seen = None
    not_floor = None
    if cam_pose is not None:
        for hz in proj.hazards:
            hazards.append(inflate_polygon(hz.region, transfer_radius(cam_pose, hz.lever_arm_m, inf), inf.quad_segs))
        if proj.floor:
            lever = max(f.lever_arm_m for f in proj.floor)
            floor_seen = as_region([p for f in proj.floor for p in polygons_of(f.region)])
            # Placed in the world with an uncertain camera pose: the floor may be smaller
            # than it looks, the not-floor larger.
            floor_seen = erode_polygon(floor_seen, transfer_radius(cam_pose, lever, inf), inf.quad_segs)
            if workspace is not None and settings.carve_unlabelled_floor:
                nf, nf_lever = project_not_floor(model, proj.floor, cam_pose, ps)
                if not nf.is_empty:
                    not_floor = inflate_polygon(nf, transfer_radius(cam_pose, nf_lever, inf), inf.quad_segs)
    footprints = [g for _, g in map_obs] + [po.footprint for po in perceived]
    if workspace is not None:
        free = free_space(workspace, hazards=hazards + ([not_floor] if not_floor is not None else []), footprints=footprints)
    else:
        if floor_seen is None or floor_seen.is_empty:
            floor_rej = [r for r in proj.rejections if r.kind == "floor"]
            if floor_rej and all(r.reason == "above_horizon" for r in floor_rej):
                raise GeometryRejection("above_horizon_only", "every floor region lies above the horizon and no map workspace is set")
            raise GeometryRejection("no_floor_and_no_map", "the scene labels no traversable floor and no map workspace is set")
        base = floor_seen
        if settings.assume_blind_zone_free and cam_pose is not None and cam_robot is not None:
            base = shapely.unary_union([base, _blind_zone(model, cam_pose, poses.get(cam_robot), robots.get(cam_robot), inf.quad_segs)])
        free = free_space(base, hazards=hazards, footprints=footprints)
    free = as_region([p for p in polygons_of(free) if p.area > settings.min_free_area_m2])

    # -- goal ----------------------------------------------------------------------------
    goal = None
    if interp is not None and cam_pose is not None and interp.scene.goal is not None:
        g = goal_from_cue(model, interp.scene.goal, cam_pose, settings.goal_radius_m)
        if isinstance(g, ItemRejection):
            rejections.append(g)
        else:
            goal = g
    if goal is None and map_prior.goal is not None:
        goal = goal_from_map(map_prior.goal, map_prior.goal_radius)

    # -- raw obstacles O -------------------------------------------------------------------
    entries: list[tuple[Obstacle, shapely.Polygon, float]] = []
    for i, (lab, g) in enumerate(map_obs):
        ob = Obstacle(
            obstacle_id=f"map/{i}", label=lab, source="map", footprint=polygon_contract(g), dynamic=False,
            confidence=1.0, reprojection_error_m=0.0, range_m=None, observed_at=observed_at,
        )
        entries.append((ob, g, 0.0))
    for po in perceived:
        assert frame is not None
        ob = Obstacle(
            obstacle_id=f"{frame.robot_id}/{frame.seq}/{po.index}", label=po.cls, source="perception",
            footprint=polygon_contract(po.footprint), dynamic=po.prior.dynamic, confidence=po.confidence,
            reprojection_error_m=po.reprojection_error_m, range_m=po.range_m, observed_at=observed_at,
        )
        entries.append((ob, po.footprint, po.lever_arm_m))

    # -- per robot: O⁺, corridor, candidate path ------------------------------------------
    goal_geom = to_shapely(goal.region) if goal is not None else None
    built: dict[str, tuple[dict[str, Polygon], dict[str, InflationTerms], BaseGeometry]] = {}
    path_sets: dict[str, tuple[BaseGeometry, list[BaseGeometry]]] = {}
    excluded: list[str] = []
    for rid, spec in robots.items():
        pose = poses[rid]
        corridor = robot_corridor(free, spec.r_robot, inf.quad_segs)
        here = shapely.Point(pose.x, pose.y)
        if corridor.is_empty or not corridor.covers(here):
            excluded.append(rid)
            continue
        terms: dict[str, InflationTerms] = {}
        for ob, _, lever in entries:
            terms[ob.obstacle_id] = inflation_terms(
                ob, r_robot=spec.r_robot, v_max=spec.v_max, robot_sigma_xy=pose.sigma_xy,
                camera_pose=cam_pose, lever_arm_m=lever, now=now, s=inf,
            )
        plus = inflate_polygons([g for _, g, _ in entries], [t.r_safe for t in terms.values()], inf.quad_segs)
        inflated = dict(zip((ob.obstacle_id for ob, _, _ in entries), polygon_contracts(list(plus)), strict=True))
        path_sets[rid] = (corridor, plus)
        built[rid] = (inflated, terms, corridor)
    if excluded:
        raise GeometryRejection(
            "corridor_excludes_robot",
            f"current position of {', '.join(excluded)} is outside its corridor",
            robots=tuple(excluded), rejections=tuple(rejections),
        )
    paths: dict[str, list[Point]] = {}
    shared_goal = [rid for rid in path_sets if robots[rid].goal is None]
    if goal is not None and shared_goal:
        paths = candidate_paths(
            {rid: (poses[rid].x, poses[rid].y) for rid in shared_goal}, goal.point,
            {rid: path_sets[rid] for rid in shared_goal}, goal_region=goal_geom,
            resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
        )
    for rid in path_sets:
        own = robots[rid].goal
        if own is not None:
            paths.update(candidate_paths(
                {rid: (poses[rid].x, poses[rid].y)}, own, {rid: path_sets[rid]},
                resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
            ))
    constraints = {
        rid: RobotConstraints(
            robot_id=rid, inflated=inflated, terms=terms,
            corridor=region_contract(corridor, settings.min_free_area_m2) if not corridor.is_empty else None,
            candidate_path=paths.get(rid, []),
        )
        for rid, (inflated, terms, corridor) in built.items()
    }

    scene = GeometricScene(
        cycle_id=cycle_id,
        observed_at=observed_at,
        expires_at=observed_at + settings.scene_expiry_s,
        frame=frame,
        obstacles=[e[0] for e in entries],
        hazards=[polygon_contract(p) for h in hazards for p in polygons_of(h)],
        free_space=region_contract(free, settings.min_free_area_m2),
        robots=constraints,
        goal=goal,
        trace=interp.trace if interp is not None else LatencyTrace(),
    )
    return ConversionResult(scene=scene, rejections=rejections)


def _associated_robot(po: ProjectedObstacle, poses: dict[str, Pose], camera_robot: str | None, within: float) -> str | None:
    # An obstacle placed along its viewing rays is not a measured robot sighting.
    if po.cls != "robot" or within <= 0.0 or po.placed_along_rays is not None:
        return None
    best, best_d = None, math.inf
    for rid, p in sorted(poses.items()):
        if rid == camera_robot:
            continue
        d = po.footprint.distance(shapely.Point(p.x, p.y))
        if d <= within and d < best_d:
            best, best_d = rid, d
    return best


def _blind_zone(
    model: CameraModel, cam_pose: Pose, pose_now: Pose | None, spec: RobotGeometrySpec | None, quad_segs: int
) -> shapely.Polygon:
    """Hull of the camera robot's disc (at frame time and now) and the visible floor's near edge."""
    r = (spec.r_robot if spec is not None else 0.3) * offset_factor(quad_segs) + 0.02
    pts = [np.asarray(shapely.Point(cam_pose.x, cam_pose.y).buffer(r, quad_segs=quad_segs).exterior.coords)]
    if pose_now is not None:
        pts.append(np.asarray(shapely.Point(pose_now.x, pose_now.y).buffer(r, quad_segs=quad_segs).exterior.coords))
    vis = model.visible_floor_body
    if not vis.is_empty:
        # Near edge of the visible floor: the two vertices nearest along the view axis
        # (the bottom image row's projection).
        ring = np.asarray(vis.exterior.coords)[:-1]
        fwd = (ring - model.t_body_cam[:2]) @ model.forward_axis_body
        near = ring[np.argsort(fwd, kind="stable")[:2]]
        pts.append(CameraModel.body_to_world(near, (cam_pose.x, cam_pose.y, cam_pose.theta)))
    return shapely.MultiPoint(np.vstack(pts)).convex_hull
