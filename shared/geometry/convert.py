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
    duplicate_obstacle_id   two obstacles of the scene carry one id (never expected: the
                            world model's keys are unique; refused rather than letting one
                            obstacle stand for, or hide, the other)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import shapely
import shapely.ops
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry.base import BaseGeometry

from contracts.pipeline import (
    FrameRef,
    GeometricScene,
    InflationTerms,
    LatencyTrace,
    Obstacle,
    Polygon,
    Pose,
    RobotConstraints,
    SceneInterpretation,
    WorldLayers,
)
from shared.geometry.camera import CameraCalibration, CameraModel
from shared.geometry.corridor import free_space, robot_corridor
from shared.geometry.fusion import Evidence, FrameView, Sighting
from shared.geometry.goal import candidate_paths, goal_from_cue, goal_from_map, progress_path
from shared.geometry.inflation import (
    InflationSettings,
    erode_polygon,
    inflate_polygon,
    inflate_polygons_memo,
    inflation_terms,
    localization_radius,
    offset_factor,
    perception_radius,
    transfer_radius,
)
from shared.geometry.polygons import (
    DegeneratePolygon,
    as_region,
    cached_contracts,
    checked_region,
    disc,
    disc_ring,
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
from shared.geometry.tracking import TrackingSettings
from shared.geometry.world_model import (
    EMPTY,
    Observation,
    RememberedObstacle,
    SiteMap,
    WorldLayersNow,
    WorldModel,
    WorldModelSettings,
    body_discs,
    frustum_world,
    observed_and_assumed_free,
    occlusion_shadows,
)
from shared.limits import at_least, at_most
from shared.team import RobotConfig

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


class MapPrior(BaseModel):
    """The configured site map, world frame. Every layer is optional; without any the
    gate knows nothing until a camera has observed it (DESIGN rule 7)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Floor the map declares known-free, as one polygon (the older name; joined with
    #: `known_free`). Trusted for static objects only.
    workspace: Polygon | None = None
    #: Floor the map declares free of static objects (furniture and hazards not listed
    #: here). People in it are handled by the occlusion rule unless the site declares
    #: otherwise (`WorldModelSettings.known_free_clears_people`).
    known_free: list[Polygon] = Field(default_factory=list)
    #: Wall footprints: never traversable, and people do not come through them.
    walls: list[Polygon] = Field(default_factory=list)
    #: Known static obstacles (label, footprint): known furniture.
    obstacles: list[tuple[str, Polygon]] = Field(default_factory=list)
    #: Known hazards (drop-offs, stairwells).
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
    #: Validity of a scene, s after its frame (issue 12): no tube step that uses the scene
    #: may end later than `expires_at` = t_observed + this (a frame older than this is
    #: refused outright). Its sets cover any age up to then: dynamic obstacles are
    #: inflated by their possible motion up to each tube step (at the reach gate), static
    #: ones do not move, and observed-free floor is eroded for people to
    #: `world_model.people_lookahead_s` after the scene is built (the settings refuse a
    #: value above that). Before issue 12: 1.5 s of age at decision time, then a 1.5 s tube.
    scene_expiry_s: float = Field(default=3.0, gt=0.0)
    #: How far in the future a frame stamp may be (clock skew), s.
    clock_tolerance_s: float = Field(default=0.05, ge=0.0)
    #: Radius of a perception goal region (open door, marker), m.
    goal_radius_m: float = Field(default=0.3, gt=0.0)
    #: Grid of the candidate-path search, m, and its largest cell count.
    path_resolution_m: float = Field(default=0.15, gt=0.0)
    path_max_cells: int = Field(default=12_000, ge=100)
    #: The camera cannot see the floor under and just ahead of itself. True: that blind
    #: zone (hull of the camera robot's footprint disc, at frame time and now, and the near
    #: edge of the visible floor) is assumed floor (the robot stands there and drove
    #: through it): in the corridor, less what is remembered or detected there, and never
    #: evidence that a remembered obstacle is gone. False: only labelled floor counts.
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
    #: The persistent world model (observed-free memory, remembered obstacles/hazards).
    world_model: WorldModelSettings = Field(default_factory=lambda: WorldModelSettings())
    #: Tracked people: velocity with a sound bound (issue 12, shared/geometry/tracking.py).
    tracking: TrackingSettings = Field(default_factory=lambda: TrackingSettings())
    #: Extra clearance from O⁺ and from the corridor's edges the candidate path is planned
    #: with (room for the tube around the centre line), m; 0 plans against the exact
    #: sets. Never used for approval.
    path_clearance_m: float = Field(default=0.15, ge=0.0)
    #: When no path reaches the goal, a path to the reachable free point nearest the goal
    #: if that is at least this much nearer than the robot (far furniture, inflated by
    #: its range, opens as the robot comes nearer: issue 12); None: no such path, the
    #: robot waits (REPLAN). Advisory like every candidate path, m.
    progress_min_gain_m: float | None = Field(default=0.5, gt=0.0)
    #: How far toward its goal a robot's way is checked for unobserved space, m.
    unobserved_lookahead_m: float = Field(default=1.5, gt=0.0)


@dataclass
class ConversionResult:
    scene: GeometricScene
    rejections: list[ItemRejection] = field(default_factory=list)
    #: The world model after this scene (None when none was given). The caller keeps it
    #: only for an accepted scene: a refused scene never enters the memory.
    world: WorldModel | None = None


def new_world_model(map_prior: MapPrior, settings: GeometrySettings) -> WorldModel:
    """The empty world model of a site: its walls and known-free floor from the map."""
    known = list(map_prior.known_free) + ([map_prior.workspace] if map_prior.workspace is not None else [])
    wm = settings.world_model
    v = wm.pedestrian_speed_mps if wm.pedestrian_speed_mps is not None else settings.inflation.pedestrian_speed_mps
    return WorldModel(settings=wm, pedestrian_speed_mps=v, site=SiteMap(walls=list(map_prior.walls), known_free=known),
                      quad_segs=settings.inflation.quad_segs)


@lru_cache(maxsize=16)
def camera_model(calibration: CameraCalibration) -> CameraModel:
    """One CameraModel per calibration (its derived matrices are cached on it)."""
    return CameraModel(calibration)


def convert(
    interp: SceneInterpretation | None,
    *,
    calibration: CameraCalibration,
    robots: Mapping[str, RobotConfig],
    poses: dict[str, Pose],
    map_prior: MapPrior,
    settings: GeometrySettings,
    now: float,
    cycle_id: int,
    world: WorldModel | None = None,
) -> GeometricScene:
    """The geometric scene for this cycle; raises GeometryRejection (→ HOLD)."""
    return convert_with_report(
        interp, calibration=calibration, robots=robots, poses=poses, map_prior=map_prior,
        settings=settings, now=now, cycle_id=cycle_id, world=world,
    ).scene


def convert_with_report(
    interp: SceneInterpretation | None,
    *,
    calibration: CameraCalibration,
    robots: Mapping[str, RobotConfig],
    poses: dict[str, Pose],
    map_prior: MapPrior,
    settings: GeometrySettings,
    now: float,
    cycle_id: int,
    world: WorldModel | None = None,
) -> ConversionResult:
    """`convert`, plus the per-item rejections for the caller's counters.

    With a `world` model (the geometry service always passes one unless it is switched
    off) free space is what the model holds — observed-free ∪ map known-free ∪ the
    robots' own bodies, minus walls, obstacles and hazards, remembered ones included —
    and the updated model comes back in the result. Without one, the scene is built
    from this frame and the map alone (unit tests of the conversion, and the
    demonstration of the old corridor)."""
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
        workspace, map_obs, map_haz = _map_sets(map_prior, min_area)
    except DegeneratePolygon as exc:
        raise GeometryRejection("degenerate_polygon", str(exc)) from exc

    # -- team robots seen by the camera are not obstacles of the scene ----------------
    perceived: list[ProjectedObstacle] = []
    mate_dets: list[ProjectedObstacle] = []  # detections of team robots
    cam_robot = frame.robot_id if frame is not None else None
    mates = associate_team_robots(proj.obstacles, poses, cam_robot, settings.robot_association_m)
    for po in proj.obstacles:
        mate = mates.get(po.index)
        known = (_known_furniture(po, map_obs, transfer_radius(cam_pose, po.lever_arm_m, inf) if cam_pose else 0.0)
                 if world is not None else None)
        if mate is not None:
            mate_dets.append(po)
            rejections.append(ItemRejection("object", po.index, po.label, "associated_with_robot", f"detection is robot {mate}"))
        elif known is not None:
            # The map's exact footprint stands for furniture it knows (trusted for
            # static objects); the detection still occludes the floor behind it.
            rejections.append(ItemRejection("object", po.index, po.label, "known_furniture", f"detection is map obstacle {known}"))
        else:
            perceived.append(po)

    # -- free space --------------------------------------------------------------------
    hazards = list(map_haz)
    floor_seen = None
    not_floor = None
    if cam_pose is not None:
        for hz in proj.hazards:
            hazards.append(inflate_polygon(hz.region, transfer_radius(cam_pose, hz.lever_arm_m, inf), inf.quad_segs))
    n_scene_hazards = len(hazards) - len(map_haz)
    if cam_pose is not None and proj.floor:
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
    layers: WorldLayersNow | None = None
    remembered: list[RememberedObstacle] = []
    # Keys of this frame's detections, `prefix/index`: unique in the world model even
    # when the camera's frame seq restarts (WorldModel.sighting_prefix, red-team F5).
    prefix = ((world.sighting_prefix(frame.robot_id, frame.seq) if world is not None
               else f"{frame.robot_id}/{frame.seq}") if frame is not None else "")
    if world is not None:
        world = _observe(world, model, proj, perceived, hazards[len(map_haz):], floor_seen, frame, cam_pose,
                         poses, robots, settings, mates=mate_dets, mapped=[g for _, g in map_obs], prefix=prefix)
        # Aged to the end of the last tube that may use this scene, not just to now.
        layers = world.layers(now, people_until=now + settings.world_model.people_lookahead_s)
        current = {f"{prefix}/{po.index}" for po in perceived} if frame is not None else set()
        # A remembered detection of furniture the map knows is that furniture: the map's
        # footprint (exact) stands for it once it is out of view. Not an entry merged from
        # several sightings (its footprint is their hull, no detection's: it may meet the
        # mapped piece where none of them did, and it stands for the objects it covers;
        # red-team finding, an unmapped cabinet dropped with it).
        remembered = [o for o in layers.obstacles if o.key not in current
                      and (o.region_override is not None
                           or not any(lab == o.label and g.intersects(o.footprint) for lab, g in map_obs))]
        # A detection of this frame that a remembered object stands for (a sighting of it
        # with a smaller uncertainty, or a set that holds this one: shared/geometry/
        # fusion.py) is that object's entry in the scene, not an obstacle of its own.
        stood_for = {k for o in remembered for k in o.stands_for} & current
        if stood_for and frame is not None:
            perceived = [po for po in perceived if f"{prefix}/{po.index}" not in stood_for]
            footprints = [g for _, g in map_obs] + [po.footprint for po in perceived]
        hazards.extend(layers.hazards)
        footprints.extend(o.footprint for o in remembered)
        # People (issue 8): map known-free floor is trusted for static objects only. A
        # person may stand in it where no camera looks, or step into it from a door or
        # from behind mapped furniture; only floor a camera observed, eroded by the
        # occlusion rule, is free of people (README, "World model"). With
        # `known_free_clears_people` off (the default) the map's floor is not part of the
        # corridor by itself; on (a site rule the lab declares: people are kept off the
        # mapped floor or in the camera's view), it is.
        parts = [g for g in (layers.observed_free,) if not g.is_empty]
        if settings.world_model.known_free_clears_people:
            parts += [g for g in (layers.known_free,) if not g.is_empty]
            if workspace is not None and map_prior.workspace not in world.site.known_free:
                parts.append(workspace)  # (a model built from this map holds it in known_free)
        parts.extend(body_discs(poses, {rid: sp.footprint_radius for rid, sp in robots.items()},
                                settings.world_model.self_margin_m, 4, union=False))
        base = shapely.unary_union(parts)
        if not layers.walls.is_empty:
            base = base.difference(layers.walls)
        free = free_space(base, hazards=hazards + ([not_floor] if not_floor is not None else []), footprints=footprints)
    elif workspace is not None:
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
    free = _drop_specks(free, settings.min_free_area_m2)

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
    # Every footprint's contract in one vectorised pass.
    # Map and remembered footprints outlive the scene: their exports are reused.
    lasting = [i < len(map_obs) + len(remembered) for i in range(len(map_obs) + len(remembered) + len(perceived))]
    shapes = cached_contracts([g for _, g in map_obs] + [o.footprint for o in remembered] + [po.footprint for po in perceived], lasting)
    for i, (lab, g) in enumerate(map_obs):
        ob = Obstacle(
            obstacle_id=f"map/{i}", label=lab, source="map", footprint=shapes[i], dynamic=False,
            confidence=1.0, reprojection_error_m=0.0, range_m=None, observed_at=observed_at,
        )
        entries.append((ob, g, 0.0))
    for o in remembered:
        ob = Obstacle(
            obstacle_id=f"mem/{o.key}", label=o.label, source="perception", footprint=shapes[len(entries)],
            dynamic=False, confidence=o.confidence, reprojection_error_m=o.reprojection_error_m, range_m=o.range_m,
            observed_at=min(o.seen_at, observed_at),
        )
        entries.append((ob, o.footprint, o.lever_arm_m))
    mem_pose = {f"mem/{o.key}": o.camera_pose for o in remembered}
    for po in perceived:
        assert frame is not None
        ob = Obstacle(
            obstacle_id=f"{prefix}/{po.index}", label=po.cls, source="perception",
            footprint=shapes[len(entries)], dynamic=po.prior.dynamic, confidence=po.confidence,
            reprojection_error_m=po.reprojection_error_m, range_m=po.range_m, observed_at=observed_at,
        )
        entries.append((ob, po.footprint, po.lever_arm_m))
    ids = [ob.obstacle_id for ob, _, _ in entries]
    if len(set(ids)) != len(ids):
        # The per-robot sets are keyed by id: one would overwrite the other's O⁺.
        twice = sorted({i for i in ids if ids.count(i) > 1})
        raise GeometryRejection("duplicate_obstacle_id", f"obstacle ids {', '.join(twice)} occur more than once",
                                rejections=tuple(rejections))

    # -- per robot: O⁺, corridor, candidate path ------------------------------------------
    goal_geom = to_shapely(goal.region) if goal is not None else None
    built: dict[str, tuple[dict[str, Polygon], dict[str, InflationTerms], BaseGeometry]] = {}
    path_sets: dict[str, tuple[BaseGeometry, list[BaseGeometry]]] = {}
    wide_sets: dict[str, tuple[BaseGeometry, list[BaseGeometry]]] = {}
    excluded: list[str] = []
    for rid, spec in robots.items():
        pose = poses[rid]
        corridor = robot_corridor(free, spec.footprint_radius, inf.quad_segs)
        here = shapely.Point(pose.x, pose.y)
        if corridor.is_empty or not corridor.covers(here):
            excluded.append(rid)
            continue
        terms: dict[str, InflationTerms] = {}
        for ob, _, lever in entries:
            terms[ob.obstacle_id] = inflation_terms(
                ob, r_robot=spec.footprint_radius, v_max=spec.v_max,
                camera_pose=mem_pose.get(ob.obstacle_id, cam_pose), lever_arm_m=lever, now=now, s=inf,
            )
        # (Obstacles that persist across scenes keep their dilation and its contract.)
        plus = inflate_polygons_memo([g for _, g, _ in entries], [t.r_safe for t in terms.values()], inf.quad_segs, lasting)
        inflated = dict(zip((ob.obstacle_id for ob, _, _ in entries), cached_contracts(plus, lasting), strict=True))
        path_sets[rid] = (corridor, plus)
        if settings.path_clearance_m > 0.0 and spec.goal is not None:
            # Plan with room for the tube around the centre line, from O⁺ and from the
            # corridor's edges (so a narrow doorway is crossed through its middle rather
            # than along the corner a shortest path hugs; issue 12). Near the start the
            # exact corridor stays usable, so a robot close to a wall still gets this
            # path; the exact sets are the fallback when there is none. Only a robot with
            # its own goal plans alone against these (the shared search does not).
            c = settings.path_clearance_m
            wide = list(shapely.buffer(np.array(plus, dtype=object), c, quad_segs=1)) if plus else []
            inner = shapely.union(shapely.buffer(corridor, -c, quad_segs=1),
                                  shapely.intersection(corridor, here.buffer(2.0 * c, quad_segs=2)))
            wide_sets[rid] = (inner, wide)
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
            found: list[Point] = []
            if rid in wide_sets:
                found = candidate_paths(
                    {rid: (poses[rid].x, poses[rid].y)}, own, {rid: wide_sets[rid]},
                    resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
                )[rid]
            if not found:
                found = candidate_paths(
                    {rid: (poses[rid].x, poses[rid].y)}, own, {rid: path_sets[rid]},
                    resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
                )[rid]
            paths[rid] = found
    if settings.progress_min_gain_m is not None:
        kinds = [("map" if ob.source == "map" else "dynamic" if ob.dynamic else "perceived") for ob, _, _ in entries]
        for rid in path_sets:
            aim = robots[rid].goal or (goal.point if goal is not None else None)
            if paths.get(rid) or aim is None or "perceived" not in kinds:
                continue
            # Only perceived furniture opens as the robot comes nearer (its inflation
            # grows with range). Walls and mapped furniture are exact, and a person in
            # the way does not go away for being driven up to (that only makes the
            # robot start and stop, the oscillation issue 12 forbids). So the robot
            # drives toward the goal as far as it can only when the way is free of the
            # map's obstacles and of people, and perceived furniture alone blocks it.
            start = (poses[rid].x, poses[rid].y)
            region = goal_geom if robots[rid].goal is None else None
            if (not _way_exists(start, aim, path_sets[rid], kinds, ("map", "dynamic"), region, settings)
                    or _way_exists(start, aim, path_sets[rid], kinds, ("map", "perceived"), region, settings)):
                continue
            corridor, plus = wide_sets.get(rid, path_sets[rid])
            paths[rid] = progress_path(
                start, aim, corridor, plus, min_gain_m=settings.progress_min_gain_m,
                resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
            ) or progress_path(
                start, aim, *path_sets[rid], min_gain_m=settings.progress_min_gain_m,
                resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
            )
    unobserved: dict[str, Point | None] = {}
    if layers is not None:
        blocked = [g for g in (layers.walls, *hazards, *footprints) if g is not None and not g.is_empty]
        for rid, (_, _, corridor) in built.items():
            aim = robots[rid].goal or (goal.point if goal is not None else None)
            unobserved[rid] = first_unobserved(corridor, blocked, poses[rid], aim, robots[rid].footprint_radius,
                                               settings.unobserved_lookahead_m)
    constraints = {
        rid: RobotConstraints(
            robot_id=rid, inflated=inflated, terms=terms,
            corridor=region_contract(corridor, settings.min_free_area_m2) if not corridor.is_empty else None,
            candidate_path=paths.get(rid, []), unobserved_ahead=unobserved.get(rid),
        )
        for rid, (inflated, terms, corridor) in built.items()
    }

    # Map and remembered hazards outlive the scene; this frame's do not.
    scene_hazards = {id(h) for h in hazards[len(map_haz):len(map_haz) + n_scene_hazards]}
    hazard_parts = [p for h in hazards for p in polygons_of(h)]
    scene = GeometricScene(
        cycle_id=cycle_id,
        observed_at=observed_at,
        # The sets hold for tube steps ending by then (see GeometrySettings.scene_expiry_s);
        # never later than the horizon the observed-free floor was eroded for.
        expires_at=min(observed_at + settings.scene_expiry_s, now + settings.world_model.people_lookahead_s),
        frame=frame,
        obstacles=[e[0] for e in entries],
        hazards=cached_contracts(hazard_parts, [id(p) not in scene_hazards for p in hazard_parts]),
        free_space=region_contract(free, settings.min_free_area_m2),
        robots=constraints,
        goal=goal,
        world=_layers_contract(layers, remembered, settings) if layers is not None else None,
        trace=interp.trace if interp is not None else LatencyTrace(),
    )
    return ConversionResult(scene=scene, rejections=rejections, world=world)


def _drop_specks(free: BaseGeometry, min_area: float) -> BaseGeometry:
    """Free space without parts of `min_area` or less (dropping free space is safe). The
    parts of a valid region are disjoint: what is kept needs no union."""
    parts = polygons_of(free)
    kept = [p for p in parts if p.area > min_area]
    if len(kept) == len(parts) and isinstance(free, shapely.Polygon | shapely.MultiPolygon):
        return free
    if not kept:
        return shapely.Polygon()
    if len(kept) == 1:
        return kept[0]
    if isinstance(free, shapely.MultiPolygon):
        return shapely.MultiPolygon(kept)
    return as_region(kept)  # (a collection: its parts may touch)


MapSets = tuple[BaseGeometry | None, list[tuple[str, BaseGeometry]], list[BaseGeometry]]
#: The last validated map (the service passes the same frozen MapPrior every cycle).
_map_cache: tuple[MapPrior, float, MapSets] | None = None


def _map_sets(map_prior: MapPrior, min_area: float) -> MapSets:
    """The map's workspace, obstacles and hazards as checked shapely regions; raises
    DegeneratePolygon. The result of the last map is reused (a MapPrior is frozen and
    shapely geometries are immutable); a broken map is never cached, so it is refused
    every cycle."""
    global _map_cache
    hit = _map_cache
    if hit is not None and hit[0] is map_prior and hit[1] == min_area:
        return hit[2]
    workspace = checked_region(to_shapely(map_prior.workspace), "map.workspace", min_area, grow=False) if map_prior.workspace else None
    map_obs = [(lab, checked_region(to_shapely(p), f"map.obstacles[{i}]", min_area)) for i, (lab, p) in enumerate(map_prior.obstacles)]
    map_haz = [checked_region(to_shapely(p), f"map.hazards[{i}]", min_area) for i, p in enumerate(map_prior.hazards)]
    out: MapSets = (workspace, map_obs, map_haz)
    _map_cache = (map_prior, min_area, out)
    return out


def _way_exists(
    start: Point, aim: Point, sets: tuple[BaseGeometry, list[BaseGeometry]], kinds: list[str],
    keep: tuple[str, ...], goal_region: BaseGeometry | None, settings: GeometrySettings,
) -> bool:
    """Whether a candidate path reaches `aim` against only the O⁺ whose kind is in `keep`."""
    corridor, plus = sets
    kept = [g for g, k in zip(plus, kinds, strict=True) if k in keep]
    return bool(candidate_paths(
        {"_": start}, aim, {"_": (corridor, kept)}, goal_region=goal_region,
        resolution=settings.path_resolution_m, max_cells=settings.path_max_cells,
    )["_"])


def _observe(
    world: WorldModel, model: CameraModel, proj: ProjectionResult, perceived: list[ProjectedObstacle],
    scene_hazards: list[BaseGeometry], floor_seen: BaseGeometry | None, frame: FrameRef | None, cam_pose: Pose | None,
    poses: dict[str, Pose], robots: Mapping[str, RobotConfig], settings: GeometrySettings,
    *, mates: list[ProjectedObstacle] = (), mapped: list[BaseGeometry] = (),  # type: ignore[assignment]
    prefix: str = "",
) -> WorldModel:
    """Feed this frame (if any) to the world model: observed-free floor with occlusion
    shadows removed, and its static detections and hazards to remember. `mates`: the
    detections associated with team robots; `mapped`: the map's furniture footprints;
    `prefix`: the frame's `WorldModel.sighting_prefix` (a sighting's key is prefix/index)."""
    if frame is None or cam_pose is None:
        return world
    inf = settings.inflation
    wm = settings.world_model
    reach = wm.observed_range_m if wm.observed_range_m is not None else model.calibration.max_range_m
    frustum = frustum_world(model.visible_floor_body, cam_pose, reach)
    eye = CameraModel.body_to_world(model.t_body_cam[:2].reshape(1, 2), (cam_pose.x, cam_pose.y, cam_pose.theta))[0]
    blind = None
    if settings.assume_blind_zone_free and frame.robot_id in robots:
        blind = _blind_zone(model, cam_pose, None, robots.get(frame.robot_id), inf.quad_segs)
    # Every detection occludes the floor behind it, team robots (associated detections
    # and known bodies) too. Their body and up to `team_shadow_m` behind them are assumed
    # free instead (README, "what is assumed"), else a robot the camera watches could
    # never leave its own shadow; assumed, not observed: never evidence that a remembered
    # obstacle or hazard is gone, and nothing farther behind counts (red-team F4).
    # Mapped furniture hides the floor behind it whether or not the VLM reported it (a
    # detection of it is not a team robot: a person may stand behind it, issue 8).
    occluders = [po.footprint for po in perceived] + [g.convex_hull for g in mapped if g.intersects(frustum)]
    # The map's walls hide the floor behind them too (a pillar inside a labelled floor
    # polygon: the floor behind it was never seen, red-team finding), one by one.
    occluders += [w.convex_hull for w in world.wall_pieces if w.intersects(frustum)]
    skip = {id(po) for po in mates} | {id(po) for po in perceived}
    occluders += [po.footprint for po in proj.obstacles if id(po) not in skip]  # known furniture
    eye_xy = (float(eye[0]), float(eye[1]))
    shade = [po.footprint for po in mates]
    # Team robots at their known poses (the interpreter may not even label them): a
    # disc grown by the motion since the frame, and the floor just behind it.
    bodies = [disc(p.x, p.y, robots[rid].footprint_radius + wm.team_shadow_margin_m, 4)
              for rid, p in poses.items() if rid != frame.robot_id and rid in robots]
    shade.extend(bodies)
    shades = occlusion_shadows(shade, eye_xy, wm.team_shadow_m)
    behind = (shades[0] if len(shades) == 1 else shapely.unary_union(shades)) if shade else None
    if behind is not None:
        behind = behind.intersection(frustum)
        if world.walls is not None and not world.walls.is_empty:
            # Never past a wall: keep the part on the robots' side of it.
            behind = shapely.unary_union([g for g in polygons_of(behind.difference(world.walls))
                                          if any(g.distance(shapely.Point(p.x, p.y)) < 1e-6 or g.contains(shapely.Point(p.x, p.y))
                                                 for rid, p in poses.items() if rid != frame.robot_id)])
    # The blind zone is assumed, not observed, like the team shadow: never evidence that a
    # remembered obstacle is gone (red-team finding: a crate just in front of the Go2 was).
    if blind is not None:
        behind = blind if behind is None or behind.is_empty else shapely.union(behind, blind)
    free, assumed = observed_and_assumed_free(
        floor_seen if floor_seen is not None else shapely.Polygon(), frustum, eye=eye_xy, occluders=occluders,
        hazards=scene_hazards, reach_m=reach + 1.0, team=shade, assumed=behind)
    # What this frame could see, for the fusion of static sightings (shared/geometry/
    # fusion.py): every detection (team robots' and known furniture's too) and the team
    # robots' bodies occlude; each has its placement uncertainty u = r_loc + r_perc.
    dets = list(proj.obstacles)
    u = [localization_radius(cam_pose, po.lever_arm_m, inf)
         + (perception_radius(po.confidence, po.reprojection_error_m, inf)) for po in dets]
    mount = math.hypot(float(model.t_body_cam[0]), float(model.t_body_cam[1]))
    det_range = wm.detection_range_m if wm.detection_range_m is not None else model.calibration.max_range_m + 3.0
    view = FrameView(
        t=frame.stamp, eye=eye_xy, wedge=detection_wedge(model, cam_pose, det_range),
        # V's blind part is where the camera robot stands (no object can), not the hull
        # in front of it, where one could stand unseen.
        blind=disc(cam_pose.x, cam_pose.y, robots[frame.robot_id].footprint_radius, inf.quad_segs)
        if blind is not None else EMPTY, walls=world.wall_pieces,
        footprints=tuple([po.footprint for po in dets] + bodies), uncertainty=tuple(u + [0.0] * len(bodies)),
        free=free, reach_m=det_range + 1.0, quad_segs=inf.quad_segs,
        eye_error_m=inf.k_sigma * (cam_pose.sigma_xy + cam_pose.sigma_theta * mount),
        view_error_m=inf.k_sigma * (cam_pose.sigma_xy + cam_pose.sigma_theta * reach),
    )
    slot = {id(po): i for i, po in enumerate(dets)}
    statics = []
    for po in perceived:
        if po.prior.dynamic:
            continue
        key = f"{prefix or world.sighting_prefix(frame.robot_id, frame.seq)}/{po.index}"
        seen = Sighting(key, view, slot[id(po)])
        rec = RememberedObstacle(
            key=key, label=po.cls, footprint=po.footprint,
            confidence=po.confidence, reprojection_error_m=po.reprojection_error_m, range_m=po.range_m,
            lever_arm_m=po.lever_arm_m, camera_pose=cam_pose, observed_at=frame.stamp, seen_at=frame.stamp,
            u_m=u[slot[id(po)]], sighting=seen, stands_for=(key,),
        )
        statics.append(replace(rec, members=(Evidence(seen, record=rec),)))
    return world.with_observation(Observation(t=frame.stamp, free=free, obstacles=statics, hazards=scene_hazards,
                                              source=(frame.robot_id, frame.seq), assumed=assumed))


@lru_cache(maxsize=16)
def _wedge_body(model: CameraModel, range_m: float) -> np.ndarray:
    """Body-frame ring of the camera's field of view on the floor, from the near edge of
    the visible floor out to `range_m` from the camera (an inscribed polygon)."""
    vis = model.visible_floor_body
    if vis.is_empty:
        return np.empty((0, 2))
    ring = np.asarray(vis.exterior.coords)[:-1]
    cam = model.t_body_cam[:2]
    f = model.forward_axis_body
    fwd = (ring - cam) @ f
    near = ring[np.argsort(fwd, kind="stable")[:2]]
    rel = ring - cam
    side = rel @ np.array([-f[1], f[0]])
    bear = np.arctan2(side, rel @ f)  # bearings about the forward axis (|.| < π/2)
    lo, hi = float(bear.min()), float(bear.max())
    yaw = math.atan2(f[1], f[0])
    arc = [cam + range_m * np.array([math.cos(yaw + a), math.sin(yaw + a)]) for a in np.linspace(lo, hi, 17)]
    pts = np.vstack([near, np.array(arc)])
    return np.asarray(shapely.get_coordinates(shapely.MultiPoint(pts).convex_hull))


def detection_wedge(model: CameraModel, cam_pose: Pose, range_m: float) -> BaseGeometry:
    """`_wedge_body` placed at the camera robot's pose (world frame)."""
    ring = _wedge_body(model, float(range_m))
    if len(ring) < 4:
        return EMPTY
    return shapely.Polygon(CameraModel.body_to_world(ring, (cam_pose.x, cam_pose.y, cam_pose.theta)))


def floor_seen_empty(floor_seen: BaseGeometry | None) -> bool:
    return floor_seen is None or floor_seen.is_empty


def first_unobserved(
    corridor: BaseGeometry, blocked: list[BaseGeometry], pose: Pose, aim: Point | None, r_robot: float,
    lookahead: float,
) -> Point | None:
    """First point of the straight way toward `aim` (up to `lookahead`) where the robot's
    centre leaves its corridor for a reason other than something known there (a wall,
    obstacle or hazard within its radius): unobserved space. None when the way ahead is
    in the corridor, blocked by something known, or there is no aim."""
    if aim is None:
        return None
    dx, dy = aim[0] - pose.x, aim[1] - pose.y
    dist = math.hypot(dx, dy)
    if not dist > 1e-6:
        return None
    reach = min(lookahead, dist)
    way = shapely.LineString([(pose.x, pose.y), (pose.x + dx / dist * reach, pose.y + dy / dist * reach)])
    if not corridor.is_empty and corridor.covers(way):
        return None  # (prepared test; the same answer as an empty difference, cheaper)
    outside = way.difference(corridor) if not corridor.is_empty else way
    if outside.is_empty:
        return None
    start = shapely.Point(pose.x, pose.y)
    nearest = min(polygons_or_lines(outside), key=lambda g: g.distance(start))
    p = shapely.ops.nearest_points(nearest, start)[0]
    # Where the centre leaves the corridor the body meets its boundary: known things
    # there make it a blocked way, not an unobserved one.
    probe = disc(p.x, p.y, r_robot * 1.25 + 0.05, 2)
    if any(g.intersects(probe) for g in blocked):
        return None
    return (float(p.x), float(p.y))


def polygons_or_lines(g: BaseGeometry) -> list[BaseGeometry]:
    return list(g.geoms) if hasattr(g, "geoms") else [g]


def _layers_contract(layers: WorldLayersNow, remembered: list[RememberedObstacle], settings: GeometrySettings) -> WorldLayers:
    return WorldLayers(
        observed_free=region_contract(layers.observed_free, settings.min_free_area_m2) if not layers.observed_free.is_empty else None,
        known_free=region_contract(layers.known_free, settings.min_free_area_m2, keep=True) if not layers.known_free.is_empty else None,
        remembered_obstacles=[f"mem/{o.key}" for o in remembered], remembered_hazards=len(layers.hazards),
        oldest_observation=layers.oldest_observation, observations=layers.observations,
    )


def _known_furniture(po: ProjectedObstacle, map_obs: list[tuple[str, BaseGeometry]], tol: float = 0.0) -> str | None:
    """Index of a map obstacle of the detection's class that its footprint overlaps, or
    comes within `tol` of: the camera pose's transfer error (k_σ·(σ_xy + σ_θ·lever arm)),
    by which the whole projection may be shifted (issue 12: at σ_xy = 0.05 m a mapped
    cabinet's detection landed 3 cm beside it and was remembered as unknown furniture
    with 1.15 m of perception inflation). The rule's assumption is unchanged: a detection
    of a mapped class where the map has that piece, up to placement, is that piece."""
    if po.prior.dynamic:
        return None
    return next((f"map/{i}" for i, (lab, g) in enumerate(map_obs)
                 if lab == po.cls and g.distance(po.footprint) <= tol), None)


def associate_team_robots(
    detections: list[ProjectedObstacle], poses: dict[str, Pose], camera_robot: str | None, within: float,
) -> dict[int, str]:
    """Which detections are team robots: detection index → robot id, one to one.

    A detection of class "robot" whose footprint lies within `within` of a team robot's
    position (the camera robot excepted) may be that robot. Each team robot is at most one
    detection: the pairs are taken nearest first, each robot and each detection once, so
    a second robot-labelled detection near a team robot (a foreign robot beside the SVEA)
    stays an obstacle (red-team F3: every such detection was dropped as the SVEA). With
    one candidate per team robot this is the nearest robot of each detection, as before
    (ties to the robot whose id sorts first)."""
    if within <= 0.0:
        return {}
    pairs = []
    for po in detections:
        # An obstacle placed along its viewing rays is not a measured robot sighting.
        if po.cls != "robot" or po.placed_along_rays is not None:
            continue
        for rid, p in sorted(poses.items()):
            if rid == camera_robot:
                continue
            d = po.footprint.distance(shapely.Point(p.x, p.y))
            if d <= within:  # (NaN never is)
                pairs.append((d, rid, po.index))
    taken: dict[int, str] = {}
    for _, rid, index in sorted(pairs):
        if index not in taken and rid not in taken.values():
            taken[index] = rid
    return taken


def _blind_zone(
    model: CameraModel, cam_pose: Pose, pose_now: Pose | None, spec: RobotConfig | None, quad_segs: int
) -> shapely.Polygon:
    """Hull of the camera robot's disc (at frame time and now) and the visible floor's near edge."""
    r = (spec.footprint_radius if spec is not None else 0.3) * offset_factor(quad_segs) + 0.02
    pts = [disc_ring(r, quad_segs) + (cam_pose.x, cam_pose.y)]
    if pose_now is not None:
        pts.append(disc_ring(r, quad_segs) + (pose_now.x, pose_now.y))
    vis = model.visible_floor_body
    if not vis.is_empty:
        # Near edge of the visible floor: the two vertices nearest along the view axis
        # (the bottom image row's projection).
        ring = np.asarray(vis.exterior.coords)[:-1]
        fwd = (ring - model.t_body_cam[:2]) @ model.forward_axis_body
        near = ring[np.argsort(fwd, kind="stable")[:2]]
        pts.append(CameraModel.body_to_world(near, (cam_pose.x, cam_pose.y, cam_pose.theta)))
    return shapely.MultiPoint(np.vstack(pts)).convex_hull
