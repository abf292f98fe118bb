"""Gate 3 end to end: the consistency gate, per-robot sets, transfer, the contract."""

from __future__ import annotations

import json
import math

import pytest
import shapely

from contracts.pipeline import GeometricScene, GoalCue, ImageRegion, Polygon, Pose, SceneObject
from shared.geometry.bench import bench_main, panel_box
from shared.geometry.convert import GeometryRejection, GeometrySettings, MapPrior
from shared.geometry.polygons import to_shapely
from tests.geometry._scenes import (
    MODEL,
    NOW,
    ROBOTS,
    WORKSPACE,
    box_on_floor,
    interp_with,
    map_prior,
    poses,
    run,
)


def _region(rc_corridor) -> shapely.geometry.base.BaseGeometry:
    parts = rc_corridor if isinstance(rc_corridor, list) else [rc_corridor]
    return shapely.unary_union([to_shapely(p) for p in parts])


def test_map_prior_only_scene_uses_the_map_and_now() -> None:
    mp = map_prior(obstacles=[("pillar", Polygon(exterior=[(3, 1), (3.5, 1), (3.5, 1.5), (3, 1.5)]))])
    scene = run(None, mp=mp)
    assert scene.observed_at == NOW and scene.frame is None
    assert [o.source for o in scene.obstacles] == ["map"]
    assert scene.goal is not None and scene.goal.source == "map"
    for rid, rc in scene.robots.items():
        assert rc.terms["map/0"].r_robot == ROBOTS[rid].footprint_radius
        assert rc.terms["map/0"].r_perc == 0.0


def test_scene_is_a_valid_contract_that_round_trips() -> None:
    scene = run(interp_with([box_on_floor(2.5, 0.3), box_on_floor(3.5, -0.6, label="person", confidence=None)]))
    again = GeometricScene.from_bytes(scene.to_bytes())
    assert again == GeometricScene.model_validate(json.loads(scene.to_bytes()))
    assert len(again.obstacles) == 2
    assert {o.source for o in again.obstacles} == {"perception"}


def test_perception_obstacles_carry_confidence_error_and_range() -> None:
    scene = run(interp_with([box_on_floor(2.5, 0.3, confidence=0.7)]))
    ob = scene.obstacles[0]
    assert ob.source == "perception" and ob.confidence == 0.7
    assert ob.reprojection_error_m > 0 and ob.range_m == pytest.approx(2.5, abs=0.3)
    assert ob.observed_at == NOW - 0.2


def test_missing_confidence_is_kept_with_maximum_perception_term() -> None:
    scene = run(interp_with([box_on_floor(2.5, 0.8, confidence=None), box_on_floor(2.5, -0.8, confidence=1.0)]))
    assert len(scene.obstacles) == 2
    none_id, sure_id = (o.obstacle_id for o in scene.obstacles)
    terms = scene.robots["go2"].terms
    assert terms[none_id].r_perc > terms[sure_id].r_perc


def test_equal_confidence_farther_detection_gets_a_larger_radius() -> None:
    scene = run(interp_with([box_on_floor(1.8, 0.0, confidence=0.85), box_on_floor(5.5, 1.5, confidence=0.85)]))
    near, far = scene.obstacles
    assert far.reprojection_error_m > near.reprojection_error_m
    t = scene.robots["svea"].terms
    assert t[far.obstacle_id].r_perc > t[near.obstacle_id].r_perc


def test_inflated_sets_contain_footprint_grown_by_r_safe() -> None:
    scene = run(interp_with([box_on_floor(3.0, 0.5)]))
    ob = scene.obstacles[0]
    fp = to_shapely(ob.footprint)
    for rc in scene.robots.values():
        plus = to_shapely(rc.inflated[ob.obstacle_id])
        r = rc.terms[ob.obstacle_id].r_safe
        assert fp.distance(plus.exterior) >= r * (1 - 1e-9)


def test_camera_pose_uncertainty_raises_the_other_robots_inflation() -> None:
    objs = [box_on_floor(3.0, 0.5)]
    calm = run(interp_with(objs, camera_pose=Pose(x=0, y=0, theta=0)))
    shaky = run(interp_with(objs, camera_pose=Pose(x=0, y=0, theta=0, sigma_xy=0.08, sigma_theta=0.03)))
    oid = calm.obstacles[0].obstacle_id
    # svea has no camera: the Go2's uncertainty still enters its r_loc (rule 5).
    assert shaky.robots["svea"].terms[oid].r_loc > calm.robots["svea"].terms[oid].r_loc + 0.1
    assert shaky.robots["go2"].terms[oid].r_loc > calm.robots["go2"].terms[oid].r_loc + 0.1


def test_footprints_use_the_camera_pose_at_frame_time_not_now() -> None:
    frame_pose = Pose(x=1.0, y=0.0, theta=0.0)
    now_pose = Pose(x=1.8, y=0.0, theta=0.0)
    obj = box_on_floor(3.0, 0.0)
    scene = run(interp_with([obj], camera_pose=frame_pose), pose_map=poses(go2=now_pose))
    c = to_shapely(scene.obstacles[0].footprint).bounds
    assert c[0] == pytest.approx(1.0 + 3.0, abs=0.3)


def test_dynamic_obstacle_is_inflated_by_its_possible_motion() -> None:
    scene = run(interp_with([box_on_floor(4.0, 1.5, label="person", width=0.5, confidence=0.9)], stamp=NOW - 0.4))
    ob = scene.obstacles[0]
    assert ob.dynamic
    # Published O⁺ covers [t_observed, t_now]; the reach gate adds the horizon per step.
    assert scene.robots["go2"].terms[ob.obstacle_id].r_motion == pytest.approx(1.5 * 0.4)
    with_horizon = GeometrySettings(inflation={"horizon_s": 1.5})
    scene = run(interp_with([box_on_floor(4.0, 1.5, label="person", width=0.5, confidence=0.9)], stamp=NOW - 0.4),
                settings=with_horizon)
    assert scene.robots["go2"].terms[scene.obstacles[0].obstacle_id].r_motion == pytest.approx(1.5 * (0.4 + 1.5))


def test_corridor_is_eroded_per_robot_and_excludes_obstacles() -> None:
    scene = run(interp_with([box_on_floor(3.0, 0.5)]))
    free = _region(scene.free_space)
    fp = to_shapely(scene.obstacles[0].footprint)
    assert not free.intersects(fp.buffer(-1e-6))
    for rid, rc in scene.robots.items():
        cor = _region(rc.corridor)
        assert free.covers(cor)
        assert free.boundary.distance(cor) >= ROBOTS[rid].footprint_radius * (1 - 1e-9)
        p = poses()[rid]
        assert cor.covers(shapely.Point(p.x, p.y))


def test_area_the_camera_sees_as_not_floor_is_removed_from_free_space_when_asked() -> None:
    hv = MODEL.horizon_v()
    # Floor labelled only on the left half of the image: the right half is not floor.
    left = ImageRegion(label="floor", polygon=[(0.0, 479.0), (320.0, 479.0), (320.0, hv + 25), (0.0, hv + 25)])
    scene = run(interp_with([], floor=[left]), settings=GeometrySettings(carve_unlabelled_floor=True))
    free = _region(scene.free_space)
    assert free.covers(shapely.Point(3.0, 1.0))  # left of the optical axis: floor
    assert not free.covers(shapely.Point(3.0, -1.0))  # right: seen, not floor
    assert free.covers(shapely.Point(-1.0, -3.0))  # out of view: the map decides
    # By default the map workspace decides where the floor is.
    default = _region(run(interp_with([], floor=[left])).free_space)
    assert default.covers(shapely.Point(3.0, -1.0))


def test_perceived_hazard_is_removed_from_free_space() -> None:
    hv = MODEL.horizon_v()
    stairs = ImageRegion(label="stairwell", polygon=[(250.0, 330.0), (390.0, 330.0), (390.0, 380.0), (250.0, 380.0)])
    scene = run(interp_with([], hazards=[stairs]))
    pts, ok = MODEL.pixels_to_floor_body([[320.0, 355.0]])
    assert ok[0] and hv < 355
    assert not _region(scene.free_space).covers(shapely.Point(*pts[0]))
    assert scene.hazards


def test_candidate_path_stays_in_the_corridor_and_outside_inflated_obstacles() -> None:
    objs = [box_on_floor(2.6, -0.1, label="box", width=0.4), box_on_floor(3.4, 1.2, label="cabinet", width=0.8)]
    scene = run(interp_with(objs), mp=map_prior(goal=(6.0, -0.5)))
    for rid, rc in scene.robots.items():
        path = rc.candidate_path
        assert len(path) >= 2, rid
        assert path[0] == (poses()[rid].x, poses()[rid].y)
        line = shapely.LineString(path)
        assert _region(rc.corridor).covers(line)
        for g in rc.inflated.values():
            assert not to_shapely(g).intersects(line)
        assert to_shapely(scene.goal.region).covers(shapely.Point(path[-1])) or path[-1] == scene.goal.point


def test_no_path_gives_an_empty_list() -> None:
    wall = Polygon(exterior=[(4.0, -4.0), (4.3, -4.0), (4.3, 4.0), (4.0, 4.0)])
    # The wall splits the workspace: there is no way to the goal.
    scene = run(None, mp=map_prior(obstacles=[("wall", wall)], goal=(7.0, 0.0)))
    assert all(rc.candidate_path == [] for rc in scene.robots.values())


def test_goal_from_an_open_door_cue() -> None:
    interp = interp_with([])
    door = GoalCue(kind="open_door", box=panel_box(MODEL, Pose(x=0, y=0, theta=0), (5.0, -1.0), 0.9, 2.0), confidence=0.8)
    interp = interp.model_copy(update={"scene": interp.scene.model_copy(update={"goal": door})})
    scene = run(interp)
    assert scene.goal is not None and scene.goal.source == "perception"
    assert math.dist(scene.goal.point, (5.0, -1.0)) < 0.5


def test_team_robot_seen_by_the_camera_is_not_an_obstacle() -> None:
    pm = poses(svea=Pose(x=3.0, y=0.0, theta=0.0))
    res = run(interp_with([box_on_floor(2.75, 0.0, label="robot", width=0.5)]), pose_map=pm, report=True)
    assert res.scene.obstacles == []
    assert [r.reason for r in res.rejections if r.kind == "object"] == ["associated_with_robot"]


def test_a_second_robot_beside_a_team_robot_stays_an_obstacle() -> None:
    # Red-team F3: every "robot" detection within 0.6 m of the SVEA was taken for the
    # SVEA; a foreign robot 0.7 m beside it vanished from every robot's O⁺. One detection,
    # the nearest, is the SVEA; the other stays an obstacle, whatever order they come in.
    pm = poses(svea=Pose(x=3.0, y=0.0, theta=0.0, sigma_xy=0.04))
    cam = Pose(x=0.0, y=0.0, theta=0.0)
    svea = SceneObject(label="robot", box=panel_box(MODEL, cam, (2.8, 0.0), 0.5, 0.4), confidence=0.9)
    foreign = SceneObject(label="robot", box=panel_box(MODEL, cam, (2.8, 0.7), 0.4, 0.4), confidence=0.9)
    for objects, foreign_index in (([svea, foreign], 1), ([foreign, svea], 0)):
        res = run(interp_with(objects), pose_map=pm, report=True)
        assert [(o.obstacle_id, o.label) for o in res.scene.obstacles] == [(f"go2/7/{foreign_index}", "robot")]
        assert [(r.index, r.reason) for r in res.rejections if r.kind == "object"] == [(1 - foreign_index, "associated_with_robot")]
        body = shapely.Point(3.0, 0.7).buffer(0.2)
        assert all(shapely.union_all([to_shapely(p) for p in rc.inflated.values()]).covers(body)
                   for rc in res.scene.robots.values())


def test_item_rejections_are_reported_not_hidden() -> None:
    hv = MODEL.horizon_v()
    lamp = SceneObject(label="lamp", box=(300.0, hv - 80, 340.0, hv - 20), confidence=0.9)
    res = run(interp_with([lamp, box_on_floor(3.0, 0.0)]), report=True)
    # The lamp cannot be placed on the floor: it is kept along its viewing rays, and that
    # is recorded (it used to be dropped, leaving its direction free).
    assert len(res.scene.obstacles) == 2
    assert ("object", 0, "placed_along_rays:above_horizon") in [(r.kind, r.index, r.reason) for r in res.rejections]


# -- the consistency gate: one test per reason -------------------------------------------


def _reason(exc: pytest.ExceptionInfo[GeometryRejection]) -> str:
    return exc.value.reason


def test_gate_scene_expired() -> None:
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([], stamp=NOW - 3.1))  # past the 3 s its sets cover (issue 12)
    assert _reason(exc) == "scene_expired"


def test_gate_scene_from_future() -> None:
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([], stamp=NOW + 0.5))
    assert _reason(exc) == "scene_from_future"


def test_gate_calibration_mismatch() -> None:
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([], camera_id="rear"))
    assert _reason(exc) == "calibration_mismatch"


def test_gate_footprint_implausible() -> None:
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([box_on_floor(2.5, 0.0, label="chair", width=2.4)]))
    assert _reason(exc) == "footprint_implausible"


def test_gate_degenerate_polygon_in_the_scene() -> None:
    flat = ImageRegion(label="stairs", polygon=[(100.0, 470.0), (200.0, 400.0), (300.0, 330.0)])
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([], hazards=[flat]))
    assert _reason(exc) == "degenerate_polygon"


def test_gate_degenerate_polygon_in_the_map() -> None:
    zero = Polygon(exterior=[(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)])
    with pytest.raises(GeometryRejection) as exc:
        run(None, mp=map_prior(obstacles=[("sliver", zero)]))
    assert _reason(exc) == "degenerate_polygon"


def test_gate_nan_box_is_degenerate() -> None:
    # The contract refuses NaN boxes; gate 3 must not rely on that alone.
    nan_obj = SceneObject.model_construct(label="chair", box=(100.0, 100.0, float("nan"), 300.0), confidence=0.5)
    interp = interp_with([])
    interp = interp.model_copy(update={"scene": interp.scene.model_copy(update={"objects": [nan_obj]})})
    with pytest.raises(GeometryRejection) as exc:
        run(interp)
    assert _reason(exc) == "degenerate_polygon"


def test_gate_above_horizon_only() -> None:
    hv = MODEL.horizon_v()
    sky = ImageRegion(label="floor", polygon=[(0.0, 0.0), (639.0, 0.0), (639.0, hv - 10), (0.0, hv - 10)])
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([], floor=[sky]), mp=MapPrior())
    assert _reason(exc) == "above_horizon_only"


def test_gate_no_floor_and_no_map() -> None:
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([], floor=[]), mp=MapPrior())
    assert _reason(exc) == "no_floor_and_no_map"
    with pytest.raises(GeometryRejection) as exc:
        run(None, mp=MapPrior())
    assert _reason(exc) == "no_floor_and_no_map"


def test_gate_corridor_excludes_robot() -> None:
    pm = poses(svea=Pose(x=3.0, y=0.2, theta=0.0))
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([box_on_floor(3.0, 0.0, label="cabinet", width=0.8)]), pose_map=pm)
    assert _reason(exc) == "corridor_excludes_robot"
    assert exc.value.robots == ("svea",)


def test_gate_missing_pose() -> None:
    with pytest.raises(GeometryRejection) as exc:
        run(None, pose_map={"go2": poses()["go2"]})
    assert _reason(exc) == "missing_pose"


def test_without_a_map_the_floor_and_blind_zone_form_the_camera_robots_corridor() -> None:
    robots = {"go2": ROBOTS["go2"]}
    scene = run(interp_with([box_on_floor(3.0, 0.6)]), robots=robots, pose_map={"go2": poses()["go2"]}, mp=MapPrior(goal=(5.0, -0.5)))
    cor = _region(scene.robots["go2"].corridor)
    assert cor.covers(shapely.Point(0.0, 0.0))
    assert cor.covers(shapely.Point(2.0, 0.0))
    assert not cor.covers(shapely.Point(-1.5, 0.0))  # behind the camera: never seen
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([]), robots=robots, pose_map={"go2": poses()["go2"]}, mp=MapPrior(),
            settings=GeometrySettings(assume_blind_zone_free=False))
    assert _reason(exc) == "corridor_excludes_robot"


def test_bench_prints_latency_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert bench_main(["--detections", "4", "--json", "--repeats", "3", "--warmup", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["detections"] == 4 and out["p50_ms"] > 0 and out["p99_ms"] >= out["p50_ms"]


def test_workspace_constant_is_a_valid_polygon() -> None:
    assert to_shapely(WORKSPACE).is_valid


def test_a_path_blocked_by_one_obstacle_detours_around_a_corner_and_stays_valid() -> None:
    from shared.geometry.goal import candidate_path

    room = shapely.box(-1.0, -3.0, 8.0, 3.0)
    panel = shapely.box(2.0, -1.0, 2.2, 1.0)
    path = candidate_path((0.0, 0.0), (5.0, 0.0), room, [panel])
    assert len(path) == 3  # start, one corner of the panel, goal: no grid search needed
    # A wide block needs two corners: the grid search takes over, the result stays valid.
    block = shapely.box(2.0, -1.0, 3.0, 1.0)
    for obstacle, p in ((panel, path), (block, candidate_path((0.0, 0.0), (5.0, 0.0), room, [block]))):
        line = shapely.LineString(p)
        assert len(p) >= 3 and room.covers(line) and not line.intersects(obstacle)


def test_a_progress_path_leads_as_near_the_goal_as_the_free_set_allows() -> None:
    from shared.geometry.goal import progress_path

    room = shapely.box(-1.0, -3.0, 10.0, 3.0)
    block = shapely.box(6.0, -3.0, 6.5, 3.0)  # closes the room: no path reaches (9, 0)
    path = progress_path((0.0, 0.0), (9.0, 0.0), room, [block])
    line = shapely.LineString(path)
    assert path[0] == (0.0, 0.0) and room.covers(line) and not line.intersects(block)
    assert 5.5 < path[-1][0] < 6.0  # up to the block, nearest the goal
    # Not worth it when the robot is already about as near as it can get.
    assert progress_path((5.8, 0.0), (9.0, 0.0), room, [block], min_gain_m=0.5) == []


def _gap_in_a_mapped_wall() -> MapPrior:
    """A mapped wall across the workspace at x = 4 with a 2.8 m gap around y = 0: wide
    enough beside a 0.9 m cabinet in its middle for the robot's body, not for its O⁺."""
    north = Polygon(exterior=[(4.0, 1.4), (4.3, 1.4), (4.3, 4.0), (4.0, 4.0)])
    south = Polygon(exterior=[(4.0, -4.0), (4.3, -4.0), (4.3, -1.4), (4.0, -1.4)])
    return map_prior(obstacles=[("wall_n", north), ("wall_s", south)], goal=(7.0, 0.0))


def test_perceived_furniture_closing_the_way_gives_a_path_toward_the_goal_as_far_as_it_is_free() -> None:
    # Far furniture is inflated by its range and closes the gap; nearer, it would shrink
    # (issue 12): the robot gets a path that brings it nearer the goal, and no further.
    scene = run(interp_with([box_on_floor(3.9, 0.0, label="cabinet", width=0.9)]), mp=_gap_in_a_mapped_wall())
    rc = scene.robots["go2"]
    path = rc.candidate_path
    assert len(path) >= 2 and path[0] == (0.0, 0.0)
    line = shapely.LineString(path)
    assert _region(rc.corridor).covers(line)
    assert not any(to_shapely(g).intersects(line) for g in rc.inflated.values())
    assert math.dist(path[-1], (7.0, 0.0)) <= 7.0 - 0.5
    # Switched off, the same scene has no path (the reasoner proposes REPLAN).
    off = run(interp_with([box_on_floor(3.9, 0.0, label="cabinet", width=0.9)]), mp=_gap_in_a_mapped_wall(),
              settings=GeometrySettings(progress_min_gain_m=None))
    assert off.robots["go2"].candidate_path == []


def test_no_progress_path_toward_a_person_in_the_way() -> None:
    # A person does not go away for being driven up to: blocked by people, the robot
    # waits (REPLAN) instead of starting and stopping in front of them.
    scene = run(interp_with([box_on_floor(3.9, 0.0, label="person", width=0.9)]), mp=_gap_in_a_mapped_wall())
    assert scene.robots["go2"].candidate_path == []
