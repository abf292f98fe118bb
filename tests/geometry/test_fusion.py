"""Fused perception uncertainty of static obstacles (issue 12, shared/geometry/fusion.py).

Furniture seen far then near keeps the near sighting's uncertainty, also when it is seen
from farther again; two objects are never merged into one without a proof.
"""

from __future__ import annotations

import math

import shapely

from contracts.pipeline import Pose
from shared.geometry.convert import GeometrySettings, convert_with_report, new_world_model
from shared.geometry.fusion import Evidence, FrameView, Sighting, same_object
from tests.geometry._scenes import CAL, ROBOTS, box_on_floor, interp_with, map_prior, poses

CABINET_X = 8.0  # world x of the cabinet; the camera robot drives along y = 0 facing +x


def _frame(x_robot: float, t: float, objects: list[tuple[float, float, str, float]], theta: float = 0.0):
    pose = Pose(x=x_robot, y=0.0, theta=theta, sigma_xy=0.02, sigma_theta=0.01)
    c, s = math.cos(theta), math.sin(theta)
    dets = [box_on_floor(c * (ox - x_robot) + s * oy, -s * (ox - x_robot) + c * oy, width=w, label=lab, confidence=0.8)
            for ox, oy, lab, w in objects]
    interp = interp_with(dets, camera_pose=pose, stamp=t - 0.1)
    interp = interp.model_copy(update={"frame": interp.frame.model_copy(update={"seq": int(round(t * 10))})})
    return interp, pose


def _drive(xs: list[float], objects, *, world=None, t0: float = 100.0, mp=None):
    settings = GeometrySettings()
    mp = mp or map_prior()
    world = world or new_world_model(mp, settings)
    scene = None
    t = t0
    for x in xs:
        interp, pose = _frame(x, t, objects)
        res = convert_with_report(interp, calibration=CAL, robots=ROBOTS, poses=poses(go2=pose), map_prior=mp,
                                  settings=settings, now=t, cycle_id=1, world=world)
        world = res.world
        scene = res.scene
        t += 0.5
    return scene, world, t


def _placement(scene, label: str = "cabinet") -> list[float]:
    """r_loc + r_perc (the robot-independent terms) of every obstacle of that class, for go2."""
    ids = [o.obstacle_id for o in scene.obstacles if o.label == label]
    terms = scene.robots["go2"].terms
    return [terms[i].r_loc + terms[i].r_perc for i in ids]


def test_furniture_seen_far_then_near_keeps_the_near_inflation_when_seen_from_farther_again():
    cab = [(CABINET_X, 0.0, "cabinet", 0.8)]
    approach = [CABINET_X - d for d in (7.0, 6.5, 6.0, 5.5, 5.0, 4.5, 4.0, 3.5, 3.0, 2.5, 2.0)]
    scene, world, t = _drive(approach, cab)
    near = _placement(scene)
    assert len(near) == 1  # one cabinet, not one per frame
    far_alone, _, _ = _drive([CABINET_X - 4.0], cab)
    assert _placement(far_alone)[0] > near[0] + 0.05  # the far view alone is less certain
    # Backing off to 4 m: the cabinet keeps its 2 m set (the new, farther sighting is the
    # same object, proven from the frames), and there is still one entry for it.
    back = [CABINET_X - d for d in (2.25, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75, 4.0)]
    scene, world, _ = _drive(back, cab, world=world, t0=t)
    kept = _placement(scene)
    assert len(kept) == 1
    assert math.isclose(kept[0], near[0], rel_tol=1e-9)
    assert any(o.obstacle_id.startswith("mem/") for o in scene.obstacles if o.label == "cabinet")


def test_two_chairs_side_by_side_are_not_merged_when_one_leaves_the_view():
    """Mis-association guard: a second chair, touching the first, must stay remembered when
    only the first is seen again (the old rule let any newer detection of the class that
    touched a remembered one replace it, and the second chair was forgotten)."""
    settings = GeometrySettings()
    mp = map_prior()
    world = new_world_model(mp, settings)
    # Frame 1: both chairs at 3 m, 0.45 m apart (their footprints touch).
    both = [(3.0, 0.0, "chair", 0.5), (3.0, 0.45, "chair", 0.5)]
    interp, pose = _frame(0.0, 100.0, both)
    r1 = convert_with_report(interp, calibration=CAL, robots=ROBOTS, poses=poses(go2=pose), map_prior=mp,
                             settings=settings, now=100.0, cycle_id=1, world=world)
    chairs = [shapely.Polygon(o.footprint.exterior) for o in r1.scene.obstacles if o.label == "chair"]
    assert len(chairs) == 2 and chairs[0].intersects(chairs[1])
    second = chairs[1]
    # Frame 2: the robot turned 30° right; the second chair is now outside the view, only
    # the first is seen, and its new footprint touches where the second one stood.
    turn = -math.radians(30.0)
    interp2, pose2 = _frame(0.0, 100.5, both[:1], theta=turn)
    r2 = convert_with_report(interp2, calibration=CAL, robots=ROBOTS, poses=poses(go2=pose2), map_prior=mp,
                             settings=settings, now=100.5, cycle_id=2, world=r1.world)
    seen = [shapely.Polygon(o.footprint.exterior) for o in r2.scene.obstacles
            if o.label == "chair" and not o.obstacle_id.startswith("mem/")]
    assert len(seen) <= 1
    kept = [shapely.Polygon(o.footprint.exterior) for o in r2.scene.obstacles if o.label == "chair"]
    assert any(k.covers(second.centroid) for k in kept), "the second chair was dropped"
    # The test is about an association: the first chair's new sighting does touch the
    # second chair's footprint (what the old rule took for the same object).
    new_first = _frame_footprints(interp2, pose2, mp, settings)
    assert any(f.intersects(second) for f in new_first)


def _frame_footprints(interp, pose, mp, settings):
    res = convert_with_report(interp, calibration=CAL, robots=ROBOTS, poses=poses(go2=pose), map_prior=mp,
                              settings=settings, now=interp.frame.stamp + 0.1, cycle_id=9, world=None)
    return [shapely.Polygon(o.footprint.exterior) for o in res.scene.obstacles if o.label == "chair"]


def _view(eye, footprints, u, *, frustum=None, t=0.0):
    frustum = frustum or shapely.box(-20, -20, 20, 20)
    return FrameView(t=t, eye=eye, wedge=frustum, blind=shapely.Polygon(), footprints=tuple(footprints),
                     uncertainty=tuple(u), free=shapely.Polygon(), reach_m=30.0)


def test_the_proof_refuses_when_another_detection_could_be_the_object():
    obj = shapely.box(5, -0.3, 5.5, 0.3)
    other = shapely.box(5.2, 0.6, 5.7, 1.2)
    a = Sighting("a", _view((0.0, 0.0), [obj, other], [0.6, 0.6]), 0)
    b = Sighting("b", _view((1.0, 0.0), [obj], [0.2]), 0)
    assert not same_object(Evidence(a), b)  # (b1): the other one's set meets b's
    a_alone = Sighting("a", _view((0.0, 0.0), [obj], [0.6]), 0)
    assert same_object(Evidence(a_alone), b)


def test_the_proof_refuses_objects_that_may_hide_each_other_from_opposite_sides():
    """Two cameras on opposite sides of a pair of boxes: each may see a different one,
    the other hidden behind it. (d) refuses; the same pair seen from one side is fused."""
    y_box = shapely.box(4.0, -0.5, 4.4, 0.5)
    a = Sighting("a", _view((0.0, 0.0), [y_box], [0.5]), 0)
    b_far_side = Sighting("b", _view((9.0, 0.0), [shapely.box(4.6, -0.5, 5.0, 0.5)], [0.3]), 0)
    assert not same_object(Evidence(a), b_far_side)
    b_same_side = Sighting("b", _view((1.0, 0.5), [shapely.box(4.05, -0.45, 4.45, 0.5)], [0.2]), 0)
    assert same_object(Evidence(a), b_same_side)


def test_the_proof_refuses_a_set_outside_the_other_frames_view():
    obj = shapely.box(5, -0.3, 5.5, 0.3)
    narrow = shapely.Polygon([(0, 0), (8, -1.0), (8, 1.0)])  # a thin frustum
    a = Sighting("a", _view((0.0, 0.0), [obj], [1.5]), 0)
    b = Sighting("b", _view((1.0, 0.0), [obj], [0.2], frustum=narrow), 0)
    assert not same_object(Evidence(a), b)  # (c2): a's set reaches out of b's view
    a_small = Sighting("a", _view((0.0, 0.0), [obj], [0.3]), 0)
    assert same_object(Evidence(a_small), b)


def _seen(key: str, view: FrameView, index: int = 0, label: str = "cabinet"):
    """The world model's record of one static sighting (as convert builds it)."""
    from shared.geometry.world_model import RememberedObstacle

    s = Sighting(key, view, index)
    rec = RememberedObstacle(key=key, label=label, footprint=view.footprints[index], confidence=0.8,
                             reprojection_error_m=0.05, range_m=5.0, lever_arm_m=5.0,
                             camera_pose=Pose(x=view.eye[0], y=view.eye[1], theta=0.0), observed_at=view.t,
                             seen_at=view.t, u_m=s.u_m, sighting=s, stands_for=(key,))
    from dataclasses import replace

    return replace(rec, members=(Evidence(s, record=rec),))


def test_an_object_absorbed_without_a_proof_is_not_dropped_by_a_later_fusion():
    """Y is seen far (a large set); Z, a second object, is then seen inside Y's set and
    absorbed (no proof that it is Y). A close sighting c proven to be Y's object must not
    shrink the entry to c's set: Z would be forgotten. The entry keeps Z's evidence, and
    the proof fails for Z (c's set is outside Z's frame's view), so the set stays.
    (The WIP rule kept only Y's evidence on absorbing and dropped Z here.)"""
    from shared.geometry.world_model import Observation, WorldModel, WorldModelSettings

    y_fp = shapely.box(4.0, -1.0, 6.0, 1.0)
    z_fp = shapely.box(4.9, -0.1, 5.1, 0.1)
    c_fp = shapely.box(4.0, 0.5, 4.6, 1.0)
    narrow = shapely.Polygon([(0, 0), (8, -1.6), (8, 1.6)])  # frame B sees Z's set, not c's
    va = _view((0.0, 0.0), [y_fp], [0.5], t=100.0)
    vb = _view((0.0, 0.0), [z_fp], [0.6], frustum=narrow, t=100.5)
    vc = _view((3.0, 0.0), [c_fp], [0.2], t=101.0)
    assert same_object(Evidence(Sighting("a", va, 0)), Sighting("c", vc, 0))  # c is Y's object
    assert not same_object(Evidence(Sighting("b", vb, 0)), Sighting("c", vc, 0))  # not proven Z's
    wm = WorldModel(settings=WorldModelSettings(), pedestrian_speed_mps=1.5)
    for key, v in (("go2/1/0", va), ("go2/2/0", vb), ("go2/3/0", vc)):
        wm.observe(Observation(t=v.t, free=shapely.Polygon(), obstacles=[_seen(key, v)], hazards=[]))
        kept = wm.layers(v.t).obstacles
        assert any(o.region.covers(z_fp) for o in kept) or v is va, f"Z dropped after {key}"
    assert any(o.region.covers(y_fp.intersection(c_fp.buffer(0.2))) for o in kept)
    # Without Z (frame B sees nothing), the close sighting does shrink Y's entry.
    wm = WorldModel(settings=WorldModelSettings(), pedestrian_speed_mps=1.5)
    for key, v in (("go2/1/0", va), ("go2/3/0", vc)):
        wm.observe(Observation(t=v.t, free=shapely.Polygon(), obstacles=[_seen(key, v)], hazards=[]))
    (only,) = wm.layers(vc.t).obstacles
    assert math.isclose(only.u_m, 0.2) and only.region.area < 0.5 * shapely.box(4, -1, 6, 1).buffer(0.5).area


def test_the_proof_needs_both_frames_within_the_memory_horizon():
    """(A3): an object put down after frame A breaks the proof, so frames further apart
    than the memory horizon are never used for one."""
    obj = shapely.box(5, -0.3, 5.5, 0.3)
    a = Sighting("a", _view((0.0, 0.0), [obj], [0.6], t=0.0), 0)
    for dt, fused in ((29.0, True), (31.0, False)):
        b = Sighting("b", _view((1.0, 0.0), [obj], [0.2], t=dt), 0)
        assert same_object(Evidence(a), b, window_s=30.0) is fused


def test_a_wall_hides_from_the_true_eye_too_and_two_objects_are_not_fused():
    """Red-team finding: the map's walls shadowed V from the estimated eye only; far
    behind a near wall corner the true eye (within the eye error) sees a wider shadow, so
    (c1) admitted an object the wall hid and two objects were proven one."""
    from shared.geometry.occlusion import occlusion_shadows

    err, reach = 0.15, 12.0  # k·σ_xy = 3 × 0.05
    wall = shapely.box(1.0, 0.0, 1.1, 3.0)
    y_obj, x_obj = shapely.box(5.9, -1.3, 6.1, -1.0), shapely.box(5.8, -0.55, 6.2, -0.35)
    true_eye_a, eye_b = (0.0, err), (6.0, 4.0)
    assert x_obj.difference(shapely.union_all(occlusion_shadows([wall], true_eye_a, reach))).area == 0.0
    wedge_a, wedge_b = shapely.box(0.2, -6, 9, 6), shapely.Polygon([(6, 4), (1, -4), (11, -4)])
    free_a = wedge_a.difference(shapely.union_all(occlusion_shadows([wall, y_obj], true_eye_a, reach) + [wall, y_obj]))
    free_b = wedge_b.difference(shapely.union_all(occlusion_shadows([x_obj], eye_b, reach) + [x_obj, wall]))
    va = FrameView(t=0.0, eye=(0.0, 0.0), wedge=wedge_a, blind=shapely.Polygon(), footprints=(y_obj,),
                   uncertainty=(0.5,), free=free_a, reach_m=reach, eye_error_m=err, view_error_m=err, walls=(wall,))
    vb = FrameView(t=5.0, eye=eye_b, wedge=wedge_b, blind=shapely.Polygon(), footprints=(x_obj,),
                   uncertainty=(0.1,), free=free_b, reach_m=reach, eye_error_m=err, view_error_m=err, walls=(wall,))
    a, b = Sighting("go2/1/0", va, 0), Sighting("go2/2/0", vb, 0)
    assert not va.view.covers(vb.sets[0])
    assert not same_object(Evidence(a).less_free(vb), b, 30.0)
