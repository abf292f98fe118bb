"""Gate 3's world model: what a user of the gate would notice (DESIGN rule 7)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from contracts.pipeline import Polygon, Pose
from shared.geometry.convert import GeometrySettings, MapPrior, convert_with_report, new_world_model
from shared.geometry.occlusion import occlusion_shadow
from shared.geometry.world_model import (
    Observation,
    RememberedObstacle,
    SiteMap,
    WorldModel,
    WorldModelSettings,
    observed_free,
)
from tests.geometry._scenes import CAL, NOW, ROBOTS, interp_with, poses

POSE = Pose(x=0.0, y=0.0, theta=0.0)


def _model(v: float = 1.5, walls: list[Polygon] | None = None, **kw: object) -> WorldModel:
    return WorldModel(settings=WorldModelSettings(**kw), pedestrian_speed_mps=v, site=SiteMap(walls=walls or []))


def _obs(t: float, free: shapely.Polygon, obstacles: list[RememberedObstacle] | None = None) -> Observation:
    return Observation(t=t, free=free, obstacles=obstacles or [], hazards=[])


def _box(x0: float, y0: float, x1: float, y1: float) -> shapely.Polygon:
    return shapely.box(x0, y0, x1, y1)


def test_observed_floor_shrinks_from_unobserved_space_at_the_pedestrian_speed():
    wm = _model()
    wm.observe(_obs(0.0, _box(0, 0, 4, 4)))
    now = wm.layers(1.0).observed_free  # 1.5 m eaten from every open side
    assert now.covers(shapely.Point(2.0, 2.0))
    assert not now.covers(shapely.Point(1.4, 2.0)) and not now.covers(shapely.Point(2.0, 2.6))
    assert wm.layers(2.0).observed_free.is_empty


def test_a_wall_is_not_a_source_of_people():
    wall = Polygon(exterior=[(-0.1, -1.0), (0.0, -1.0), (0.0, 5.0), (-0.1, 5.0)])
    wm = _model(walls=[wall])
    wm.observe(_obs(0.0, _box(0, 0, 4, 4)))
    now = wm.layers(1.0).observed_free
    assert now.covers(shapely.Point(0.3, 2.0))  # next to the wall: kept
    assert not now.covers(shapely.Point(3.7, 2.0))  # next to open floor: eroded


def test_no_person_can_reach_what_is_kept_randomised():
    rng = np.random.default_rng(3)
    wm = _model()
    region = _box(0, 0, 3, 2).union(_box(2, 0, 5, 4))
    wm.observe(_obs(0.0, region))
    for dt in (0.1, 0.4, 0.8):
        kept = wm.layers(dt).observed_free
        for _ in range(400):
            start = rng.uniform(-1, 6, size=2)
            if region.contains(shapely.Point(*start)):
                continue  # nobody was inside observed-free floor
            ang = rng.uniform(0, 2 * np.pi)
            end = start + 1.5 * dt * rng.uniform(0, 1) * np.array([np.cos(ang), np.sin(ang)])
            assert not kept.contains(shapely.Point(*end))


def test_without_erosion_the_randomised_check_finds_a_person():
    # Fault injection for the test above: a model that never ages observed floor keeps
    # space a person outside it can walk into.
    wm = _model(v=0.0)
    wm.observe(_obs(0.0, _box(0, 0, 4, 4)))
    assert wm.layers(0.5).observed_free.covers(shapely.Point(0.2, 2.0))


def test_memory_horizon_forgets_observed_floor_and_obstacles():
    wall = Polygon(exterior=[(-1, -1), (5, -1), (5, 5), (-1, 5)], holes=[[(-0.5, -0.5), (4.5, -0.5), (4.5, 4.5), (-0.5, 4.5)]])
    wm = _model(walls=[wall], memory_horizon_s=5.0)
    cab = RememberedObstacle(key="go2/1/0", label="cabinet", footprint=_box(3, 3, 3.5, 3.5), confidence=0.9,
                             reprojection_error_m=0.05, range_m=3.0, lever_arm_m=3.0, camera_pose=POSE,
                             observed_at=0.0, seen_at=0.0)
    wm.observe(_obs(0.0, _box(-0.5, -0.5, 4.5, 4.5), [cab]))  # a closed room: nobody comes in
    assert not wm.layers(4.0).observed_free.is_empty and len(wm.layers(4.0).obstacles) == 1
    later = wm.layers(7.0)
    assert later.observed_free.is_empty and later.obstacles == []


def test_an_obstacle_out_of_view_is_remembered_until_seen_absent():
    wm = _model()
    cab = RememberedObstacle(key="go2/1/0", label="cabinet", footprint=_box(3, 3, 3.5, 3.5), confidence=0.9,
                             reprojection_error_m=0.05, range_m=3.0, lever_arm_m=3.0, camera_pose=POSE,
                             observed_at=0.0, seen_at=0.0)
    wm.observe(_obs(0.0, _box(0, 0, 2, 2), [cab]))
    wm.observe(_obs(1.0, _box(0, 0, 2, 2)))  # looked elsewhere: still there
    assert [o.key for o in wm.layers(1.0).obstacles] == ["go2/1/0"]
    wm.observe(_obs(2.0, _box(2.5, 2.5, 4, 4)))  # its floor seen free: gone
    assert wm.layers(2.0).obstacles == []


def test_the_floor_behind_an_obstacle_is_not_observed():
    cab = _box(2.0, -0.3, 2.5, 0.3)
    f = observed_free(_box(0.5, -2, 6, 2), _box(0, -3, 8, 3), eye=(0.0, 0.0), occluders=[cab], hazards=[], reach_m=8)
    assert not f.covers(shapely.Point(4.0, 0.0))  # in the shadow
    assert f.covers(shapely.Point(4.0, 1.5))
    assert occlusion_shadow(cab, (0.0, 0.0), 5.0).covers(shapely.Point(6.0, 0.0))


def test_no_map_and_no_view_of_a_robot_means_it_waits_in_place():
    # The camera-less robot stands where no camera looks and no map declares free: its
    # corridor is its own body, it is told its way is unobserved.
    settings = GeometrySettings()
    mp = MapPrior(goal=(6.0, -2.0))
    res = convert_with_report(interp_with([]), calibration=CAL, robots=ROBOTS, poses=poses(), map_prior=mp,
                              settings=settings, now=NOW, cycle_id=1, world=new_world_model(mp, settings))
    rid = next(r for r in ROBOTS if r != "go2")
    rc = res.scene.robots[rid]
    assert rc.unobserved_ahead is not None
    assert res.scene.world is not None and res.scene.world.observations == 1


@pytest.mark.parametrize("old_rule", [False, True])
def test_map_known_free_floor_that_no_camera_observed_is_not_free_of_people(old_rule):
    """Known-free floor is trusted for static objects only (issue 8): under the sound rule
    (`known_free_clears_people=False`, the default) a person may stand there unobserved,
    so it is not in the corridor. The site rule puts it there: the check then differs,
    which is what makes the `False` case evidence."""
    assert WorldModelSettings().known_free_clears_people is False  # the sound rule is the default; a site declares the other
    wm = WorldModelSettings(known_free_clears_people=old_rule)
    settings = GeometrySettings(world_model=wm)
    area = Polygon(exterior=[(-1.5, -3.5), (9.0, -3.5), (9.0, 3.5), (-1.5, 3.5)])
    mp = MapPrior(known_free=[area], goal=(6.0, -2.0))
    res = convert_with_report(None, calibration=CAL, robots=ROBOTS, poses=poses(), map_prior=mp, settings=settings,
                              now=NOW, cycle_id=1, world=new_world_model(mp, settings))
    free = shapely.unary_union([shapely.Polygon(p.exterior, p.holes) for p in
                                (res.scene.free_space if isinstance(res.scene.free_space, list) else [res.scene.free_space])])
    assert free.covers(shapely.Point(7.0, 2.5)) is old_rule
    assert res.scene.world is not None and res.scene.world.known_free is not None  # still the map's layer


def test_observed_known_free_floor_outlives_the_memory_horizon_but_not_the_erosion():
    """In known-free floor static objects are ruled out by the map, so observed floor
    there is not forgotten after the horizon; people still erode it from unobserved
    space (here: the room is walled on three sides, open to the east)."""
    walls = [Polygon(exterior=e) for e in ([(-0.2, -0.2), (10, -0.2), (10, 0), (-0.2, 0)],
                                          [(-0.2, 4), (10, 4), (10, 4.2), (-0.2, 4.2)],
                                          [(-0.2, -0.2), (0, -0.2), (0, 4.2), (-0.2, 4.2)])]
    known = [Polygon(exterior=[(0, 0), (6, 0), (6, 4), (0, 4)])]
    for k in (known, []):
        wm = WorldModel(settings=WorldModelSettings(memory_horizon_s=5.0), pedestrian_speed_mps=0.1,
                        site=SiteMap(walls=walls, known_free=k))
        wm.observe(_obs(0.0, _box(0, 0, 8, 4)))
        later = wm.layers(20.0).observed_free
        if k:
            assert later.covers(shapely.Point(1.0, 2.0))  # kept past the 5 s horizon
            assert not later.covers(shapely.Point(7.5, 2.0))  # 2 m eroded from the open east side
        else:
            assert later.is_empty  # forgotten after the horizon


def test_observed_floor_is_kept_free_of_people_until_the_last_tube_that_uses_it_ends():
    # A scene is used for up to its expiry and each command's tube runs on to standstill:
    # a person stepping out of unobserved space meanwhile must not reach a corridor point.
    rng = np.random.default_rng(5)
    wm = _model()
    region = _box(0, 0, 5, 4)
    wm.observe(_obs(0.0, region))
    now, until = 0.2, 0.2 + 3.0
    kept = wm.layers(now, people_until=until).observed_free
    at_now = wm.layers(now).observed_free
    assert kept.area < at_now.area  # the look-ahead erodes further than the age alone
    for _ in range(400):
        start = rng.uniform(-1, 6, size=2)
        if region.contains(shapely.Point(*start)):
            continue
        ang = rng.uniform(0, 2 * np.pi)
        end = start + 1.5 * until * rng.uniform(0, 1) * np.array([np.cos(ang), np.sin(ang)])
        assert not kept.contains(shapely.Point(*end))
    # Fault injection: aged only to `now`, a person walking during the tube gets in.
    assert at_now.contains(shapely.Point(0.2 + 1.5 * 0.2 + 0.5, 2.0))


def test_a_detection_of_mapped_furniture_shifted_by_the_camera_pose_error_is_that_furniture():
    """Issue 12: with σ_xy = 0.05 m a mapped cabinet's detection can land a few cm beside
    it; within the camera pose's transfer error it is the mapped piece (not an unknown
    one with maximum perception inflation), further away it is not."""
    import shapely

    from shared.geometry.convert import _known_furniture
    from shared.geometry.projection import ProjectedObstacle

    mapped = [("cabinet", shapely.box(7.35, 0.05, 7.85, 0.85))]

    def det(x0: float, cls: str = "cabinet") -> ProjectedObstacle:
        from shared.geometry.projection import ProjectionSettings

        _, prior = ProjectionSettings().priors.lookup(cls)
        return ProjectedObstacle(index=0, label=cls, cls=cls, prior=prior, footprint=shapely.box(x0, 0.1, x0 + 0.4, 0.8),
                                 near_edge=np.zeros((2, 2)), width_m=0.4, confidence=None, reprojection_error_m=0.5,
                                 range_m=4.8, lever_arm_m=4.8, truncated=False)

    assert _known_furniture(det(7.88), mapped) is None  # 3 cm beside: no overlap
    assert _known_furniture(det(7.88), mapped, tol=0.29) == "map/0"  # within the transfer error
    assert _known_furniture(det(8.3), mapped, tol=0.29) is None  # 0.45 m away: another piece
    assert _known_furniture(det(7.88, "chair"), mapped, tol=0.29) is None  # another class


def _frame_seq(interp, seq: int):  # type: ignore[no-untyped-def]
    return interp.model_copy(update={"frame": interp.frame.model_copy(update={"seq": seq})})


def test_a_camera_that_restarts_its_frame_seq_forgets_no_remembered_obstacle():
    """Red-team F5: a restarted camera agent counts its frame seq from 0 again. A new
    frame with a remembered obstacle's seq took it for its own detection (it vanished
    from the scene), and two remembered obstacles with one key made every later scene
    fail with a bare ValueError (duplicate obstacle ids)."""
    from contracts.pipeline import SceneObject
    from shared.geometry.bench import panel_box
    from tests.geometry._scenes import MODEL, box_on_floor, map_prior

    settings, mp = GeometrySettings(), map_prior()
    ahead = Pose(x=0.0, y=0.0, theta=0.0, sigma_xy=0.02, sigma_theta=0.01)
    away = Pose(x=0.0, y=0.0, theta=2.5, sigma_xy=0.02, sigma_theta=0.01)  # the box is out of view
    box_at = shapely.box(3.6, -0.25, 4.0, 0.25)
    world = new_world_model(mp, settings)

    def scene_of(objects, pose: Pose, seq: int, now: float, floor=None):  # type: ignore[no-untyped-def]
        nonlocal world
        out = convert_with_report(_frame_seq(interp_with(objects, camera_pose=pose, stamp=now - 0.2, floor=floor), seq),
                                  calibration=CAL, robots=ROBOTS, poses=poses(go2=pose), map_prior=mp,
                                  settings=settings, now=now, cycle_id=seq, world=world)
        world = out.world
        return out.scene

    def box_in(scene) -> bool:  # type: ignore[no-untyped-def]
        from shared.geometry.polygons import to_shapely
        return any(to_shapely(o.footprint).intersection(box_at).area > 0.5 * box_at.area for o in scene.obstacles)

    box = SceneObject(label="box", box=panel_box(MODEL, ahead, (3.6, 0.0), 0.5, 0.3), confidence=0.9)
    assert box_in(scene_of([box], ahead, 120, NOW))
    assert box_in(scene_of([], away, 121, NOW + 0.5, floor=[]))
    # The camera agent restarts; 10 s later its seq is back at 120, a chair in view.
    assert box_in(scene_of([], away, 119, NOW + 10.0, floor=[]))
    chair = box_on_floor(3.0, 0.5, label="chair", confidence=0.9, pose=away)
    reused = scene_of([chair], away, 120, NOW + 10.2, floor=[])
    assert box_in(reused)  # the remembered box is still an obstacle of the scene
    assert len(reused.obstacles) == 2
    later = scene_of([], away, 121, NOW + 10.4, floor=[])  # no ValueError
    assert box_in(later) and len(later.obstacles) == 2
    assert len({o.obstacle_id for o in later.obstacles}) == 2


def test_sighting_keys_stay_plain_while_the_frame_seq_increases():
    # Runs without a restart keep the ids they always had (robot/seq/index).
    wm = _model()
    assert wm.sighting_prefix("go2", 5) == "go2/5"
    wm.observe(Observation(t=0.0, free=_box(0, 0, 1, 1), obstacles=[], hazards=[], source=("go2", 5)))
    assert wm.sighting_prefix("go2", 6) == "go2/6"
    assert wm.sighting_prefix("svea", 5) == "svea/5"  # each camera robot counts its own
    restarted = wm.sighting_prefix("go2", 0)
    assert restarted != "go2/0" and restarted.startswith("go2/0")


def test_two_obstacles_with_one_id_refuse_the_scene_with_a_reason_not_a_bare_error():
    # Red-team F5 (b): the guard behind the unique keys. Were two remembered objects ever
    # to share a key, one would overwrite the other's O⁺: the scene is refused (HOLD).
    from shared.geometry.convert import GeometryRejection
    from tests.geometry._scenes import map_prior

    settings, mp = GeometrySettings(), map_prior()
    world = new_world_model(mp, settings)

    def cabinet(x: float) -> RememberedObstacle:
        return RememberedObstacle(key="go2/120/0", label="cabinet", footprint=_box(x, 2.0, x + 0.5, 2.5), confidence=0.9,
                                  reprojection_error_m=0.05, range_m=3.0, lever_arm_m=3.0, camera_pose=POSE,
                                  observed_at=NOW - 1.0, seen_at=NOW - 1.0)

    world = world.with_observation(_obs(NOW - 1.0, shapely.Polygon(), [cabinet(3.0), cabinet(6.0)]))
    assert len(world.layers(NOW).obstacles) == 2
    with pytest.raises(GeometryRejection) as refused:
        convert_with_report(None, calibration=CAL, robots=ROBOTS, poses=poses(), map_prior=mp, settings=settings,
                            now=NOW, cycle_id=1, world=world)
    assert refused.value.reason == "duplicate_obstacle_id" and "mem/go2/120/0" in refused.value.detail


def _team_shadow_frames(box_x: float):  # type: ignore[no-untyped-def]
    """Frame 1 sees an unmapped box on the camera axis; frame 2 (seq 8) sees the SVEA,
    labelled "robot", at (2.5, 0) between the camera and the box; frame 3 (seq 9) looks
    away while the SVEA backs off. Returns the three conversion results."""
    from contracts.pipeline import SceneObject
    from shared.geometry.bench import panel_box
    from tests.geometry._scenes import MODEL, map_prior

    settings, mp = GeometrySettings(), map_prior()
    cam = Pose(x=0.0, y=0.0, theta=0.0, sigma_xy=0.02, sigma_theta=0.01)
    away = Pose(x=0.0, y=0.0, theta=2.5, sigma_xy=0.02, sigma_theta=0.01)
    box = SceneObject(label="box", box=panel_box(MODEL, cam, (box_x, 0.0), 0.5, 0.3), confidence=0.9)
    svea = SceneObject(label="robot", box=panel_box(MODEL, cam, (2.25, 0.0), 0.5, 0.5), confidence=0.9)
    frames = [
        (_frame_seq(interp_with([box], camera_pose=cam, stamp=NOW - 1.2), 7), NOW - 1.0,
         poses(go2=cam, svea=Pose(x=0.0, y=-2.0, theta=0.0, sigma_xy=0.04))),
        (_frame_seq(interp_with([svea], camera_pose=cam, stamp=NOW - 0.2), 8), NOW,
         poses(go2=cam, svea=Pose(x=2.5, y=0.0, theta=0.0, sigma_xy=0.04))),
        (_frame_seq(interp_with([], floor=[], camera_pose=away, stamp=NOW + 0.3), 9), NOW + 0.5,
         poses(go2=away, svea=Pose(x=1.0, y=-1.5, theta=0.0, sigma_xy=0.04))),
    ]
    world, out = new_world_model(mp, settings), []
    for interp, now, at in frames:
        res = convert_with_report(interp, calibration=CAL, robots=ROBOTS, poses=at, map_prior=mp, settings=settings,
                                  now=now, cycle_id=interp.frame.seq, world=world)
        world = res.world
        out.append(res)
    return out


@pytest.mark.parametrize("box_x", [3.6, 6.3])  # inside and beyond the 3 m team shadow
def test_a_box_a_team_robot_now_hides_is_not_forgotten(box_x: float):
    """Red-team F4: the floor behind a team robot is assumed free, not observed; it counted
    as "re-observed absent" and the box the SVEA hid was forgotten, then lay in the SVEA's
    corridor outside every O⁺."""
    from shared.geometry.polygons import to_shapely

    box_at = shapely.box(box_x, -0.25, box_x + 0.4, 0.25)
    for res in _team_shadow_frames(box_x)[1:]:
        scene = res.scene
        assert any(o.obstacle_id.startswith("mem/") and to_shapely(o.footprint).intersects(box_at)
                   for o in scene.obstacles)
        plus = shapely.union_all([to_shapely(p) for p in scene.robots["svea"].inflated.values()])
        assert plus.covers(box_at)


def test_floor_behind_a_team_robot_counts_as_free_only_up_to_team_shadow_m():
    # The SVEA's body ends at x = 3.0 (with the motion margin): floor up to 3 m behind it
    # is assumed free, floor the VLM labels farther behind it is hidden, not observed.
    world = _team_shadow_frames(3.6)[1].world
    free = world.layers(NOW - 0.2).observed_free
    assert free.covers(shapely.Point(2.5, 0.0))  # the body
    assert free.covers(shapely.Point(5.0, 0.0))  # within team_shadow_m behind it
    assert not free.intersects(shapely.Point(7.0, 0.0))  # beyond it: not observed
    assert not free.intersects(shapely.box(3.6, -0.25, 4.0, 0.25).centroid)  # the hidden box stays out


def test_assumed_floor_over_a_remembered_hazard_keeps_it_and_stays_out_of_the_floor_layer():
    wm = _model()
    drop = _box(3, -0.5, 4, 0.5)
    wm.observe(Observation(t=0.0, free=_box(0, -1, 2.5, 1), obstacles=[], hazards=[drop]))
    wm.observe(Observation(t=0.1, free=EMPTY_FLOOR, obstacles=[], hazards=[], assumed=_box(2.5, -1, 5, 1)))
    now = wm.layers(0.1)
    assert now.hazards and now.hazards[0].covers(drop)  # assumed floor is no evidence it is gone
    assert not now.observed_free.intersects(drop.centroid)


EMPTY_FLOOR = shapely.Polygon()


def test_the_floor_behind_a_mapped_wall_is_not_observed():
    """Red-team finding: walls cast no occlusion shadow, so the floor a VLM's coarse floor
    polygon labels behind a pillar counted as observed free (no boundary with unobserved
    space, so no erosion ever removed it) and lay in the corridor."""
    from shared.geometry.convert import convert_with_report
    from tests.geometry._scenes import map_prior

    pillar = Polygon(exterior=[(2.0, -0.3), (2.4, -0.3), (2.4, 0.3), (2.0, 0.3)])
    mp = map_prior(walls=[pillar])
    settings = GeometrySettings()
    res = convert_with_report(interp_with([]), calibration=CAL, robots=ROBOTS, poses=poses(), map_prior=mp,
                              settings=settings, now=NOW, cycle_id=3, world=new_world_model(mp, settings))
    free = res.world.layers(NOW).observed_free
    assert free.covers(shapely.Point(3.5, 1.5))  # beside the pillar: seen
    assert not free.intersects(shapely.Point(3.5, 0.0))  # behind it: never seen


def test_an_entry_merged_from_two_sightings_is_not_taken_for_the_mapped_furniture_its_hull_meets():
    """Red-team finding: the merge rule keeps the hull of two sightings; the hull met a
    mapped cabinet that neither sighting met, the entry was taken for that cabinet and
    dropped, and the unmapped cabinet it stood for lay outside every O⁺."""
    from shared.geometry.polygons import to_shapely
    from shared.geometry.world_model import RememberedObstacle
    from tests.geometry._scenes import map_prior

    mapped, unmapped = _box(6.05, 1.2, 7.05, 1.55), _box(5.9, 3.0, 6.3, 3.4)
    settings = GeometrySettings()
    mp = map_prior(obstacles=[("cabinet", Polygon(exterior=list(mapped.exterior.coords)[:-1]))])
    world = new_world_model(mp, settings)
    cam = Pose(x=0.0, y=0.0, theta=0.0, sigma_xy=0.02, sigma_theta=0.01)
    for seq, fp in ((1, _box(5, 1, 6, 2)), (2, _box(5.6, 1.6, 6.6, 2.6))):  # far sightings, u = 1 m
        t = NOW - 3.0 + seq
        world.observe(Observation(t=t, free=shapely.Polygon(), hazards=[], source=("go2", seq), obstacles=[
            RememberedObstacle(key=f"go2/{seq}/0", label="cabinet", footprint=fp, confidence=0.2,
                               reprojection_error_m=0.3, range_m=7.0, lever_arm_m=7.0, camera_pose=cam,
                               observed_at=t, seen_at=t, u_m=1.0)]))
    (entry,) = world.layers(NOW - 1.0).obstacles
    assert entry.region_override is not None and entry.footprint.intersects(mapped) and entry.region.covers(unmapped)
    away = Pose(x=0.0, y=0.0, theta=3.14159, sigma_xy=0.02, sigma_theta=0.01)
    frame = interp_with([], camera_pose=away, stamp=NOW - 0.2, floor=[])
    frame = frame.model_copy(update={"frame": frame.frame.model_copy(update={"seq": 3})})
    scene = convert_with_report(frame, calibration=CAL, robots=ROBOTS, poses=poses(go2=away), map_prior=mp,
                                settings=settings, now=NOW, cycle_id=3, world=world).scene
    for rc in scene.robots.values():
        assert shapely.union_all([to_shapely(p) for p in rc.inflated.values()]).covers(unmapped)


def _wall(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return Polygon(exterior=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def test_a_crate_against_a_wall_is_not_forgotten_by_the_gap_the_wall_rule_fills():
    """Red-team finding: the gap (≤ 0.18 m) between observed floor and a wall was added to
    the observed floor, and counted as evidence: a crate 0.15 m deep against the wall,
    seen before, was forgotten when a later frame saw the lane only from y = 0.16 on."""
    wm = _model(walls=[_wall(-0.2, -0.2, 6.2, 0.0), _wall(-0.2, 1.4, 6.2, 1.6)], known_free_clears_people=False)
    crate = _box(2.0, 0.0, 3.0, 0.15)
    rec = RememberedObstacle(key="go2/1/0", label="box", footprint=crate, confidence=0.9, reprojection_error_m=0.02,
                             range_m=2.0, lever_arm_m=2.0, camera_pose=POSE, observed_at=0.0, seen_at=0.0)
    wm.observe(_obs(0.0, _box(0.0, 0.0, 6.0, 1.4).difference(crate), [rec]))
    wm.observe(_obs(0.5, _box(0.0, 0.16, 6.0, 1.4)))
    layers = wm.layers(0.5)
    assert [o.key for o in layers.obstacles] == ["go2/1/0"]
    assert layers.observed_free.intersection(crate).area < 1e-9
    assert layers.observed_free.covers(shapely.Point(4.0, 0.05))  # the gap itself is still floor (people)


def test_the_camera_robots_blind_zone_is_not_evidence_that_a_crate_is_gone():
    """Red-team finding: the blind zone in front of the Go2 (the hull of its body and the
    view's near edge) joined the observed floor: a crate seen ahead, then under the view's
    near edge once the Go2 drove up to it, was forgotten as "re-observed absent"."""
    from shared.geometry.polygons import to_shapely
    from tests.geometry._scenes import box_on_floor, map_prior

    settings, mp = GeometrySettings(), map_prior()
    world = new_world_model(mp, settings)
    crate_at = 2.0
    first = interp_with([box_on_floor(crate_at, 0.0, width=0.3, label="box")], stamp=NOW - 1.2)
    world = convert_with_report(first, calibration=CAL, robots=ROBOTS, poses=poses(), map_prior=mp, settings=settings,
                                now=NOW - 1.0, cycle_id=1, world=world).world
    assert [o.label for o in world.layers(NOW - 1.0).obstacles] == ["box"]
    near = Pose(x=crate_at - 0.45, y=0.0, theta=0.0)  # the crate now under the view's near edge
    second = interp_with([], camera_pose=near, stamp=NOW - 0.2)
    second = second.model_copy(update={"frame": second.frame.model_copy(update={"seq": 8})})
    res = convert_with_report(second, calibration=CAL, robots=ROBOTS, poses=poses(go2=near), map_prior=mp,
                              settings=settings, now=NOW, cycle_id=2, world=world)
    assert [o.label for o in res.world.layers(NOW).obstacles] == ["box"]
    crate = shapely.box(crate_at - 0.05, -0.15, crate_at + 0.25, 0.15)
    plus = shapely.union_all([to_shapely(p) for p in res.scene.robots["svea"].inflated.values()])
    assert plus.intersects(crate)
