"""Detections that cannot be placed are never dropped; unknown is the most dangerous class."""

from __future__ import annotations

import pytest
import shapely

from contracts.pipeline import ObjectLabel, Pose, SceneObject
from shared.geometry.convert import GeometryRejection
from shared.geometry.polygons import to_shapely
from shared.geometry.priors import (
    DEFAULT_CLASSES,
    ClassPrior,
    ClassPriors,
    PriorsError,
    load_class_priors,
)
from tests.geometry._scenes import MODEL, box_on_floor, interp_with, poses, run


def test_a_person_in_normal_pixels_above_the_horizon_still_blocks_its_direction() -> None:
    # A box whose bottom edge is above the horizon (a model's box cut short, or a person on
    # a balcony): the old geometry dropped it and the path toward it was free.
    hv = MODEL.horizon_v()
    person = SceneObject(label="person", box=(300.0, hv - 120, 340.0, hv - 10), confidence=0.9)
    res = run(interp_with([person]), report=True)
    assert len(res.scene.obstacles) == 1
    ob = res.scene.obstacles[0]
    assert ob.dynamic and ob.confidence is None
    # It covers the floor straight ahead of the camera, from near to far.
    fp = to_shapely(ob.footprint)
    assert fp.covers(shapely.Point(2.0, 0.0)) and fp.covers(shapely.Point(6.0, 0.0))
    assert "placed_along_rays:above_horizon" in {r.reason for r in res.rejections}
    for rc in res.scene.robots.values():
        assert ob.obstacle_id in rc.inflated


def test_unknown_labels_are_dynamic_with_maximum_perception_uncertainty() -> None:
    said = box_on_floor(3.0, 0.0, label="boy", confidence=0.95)
    assert said.label is ObjectLabel.UNKNOWN
    named = box_on_floor(3.0, 0.0, label="chair", confidence=0.95)
    unknown_scene = run(interp_with([said]))
    chair_scene = run(interp_with([named]))
    u, c = unknown_scene.obstacles[0], chair_scene.obstacles[0]
    assert u.dynamic and u.confidence is None
    assert not c.dynamic and c.confidence == 0.95
    tu = unknown_scene.robots["svea"].terms[u.obstacle_id]
    tc = chair_scene.robots["svea"].terms[c.obstacle_id]
    assert tu.r_perc > tc.r_perc  # maximum perception uncertainty
    assert tu.r_motion > 0.0 == tc.r_motion  # moves at the pedestrian bound


def test_unknown_is_at_least_as_inflated_as_a_person() -> None:
    u = run(interp_with([box_on_floor(3.0, 0.0, label="worker", confidence=0.9)]))
    p = run(interp_with([box_on_floor(3.0, 0.0, label="person", confidence=0.9)]))
    ru = u.robots["svea"].terms[u.obstacles[0].obstacle_id].r_safe
    rp = p.robots["svea"].terms[p.obstacles[0].obstacle_id].r_safe
    assert ru >= rp


def test_a_prior_table_that_makes_unknown_static_is_refused(tmp_path) -> None:
    classes = dict(DEFAULT_CLASSES)
    classes["unknown"] = ClassPrior(depth_m=0.6, typical_width_m=(0.2, 1.0), plausible_width_m=(0.05, 5.0), dynamic=False)
    with pytest.raises(ValueError, match="unknown.dynamic"):
        ClassPriors(classes=classes)
    path = tmp_path / "priors.yaml"
    path.write_text("classes:\n  unknown: {depth_m: 0.6, typical_width_m: [0.2, 1.0], plausible_width_m: [0.05, 5.0]}\n")
    with pytest.raises(PriorsError):
        load_class_priors(path)


def test_a_robot_label_placed_along_rays_is_not_mistaken_for_a_team_robot() -> None:
    hv = MODEL.horizon_v()
    robot = SceneObject(label="robot", box=(300.0, hv - 60, 340.0, hv - 5), confidence=0.9)
    # The SVEA stands on those rays: a measured robot box there would be the SVEA itself.
    pm = poses(svea=Pose(x=4.0, y=0.0, theta=0.0, sigma_xy=0.04))
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with([robot]), pose_map=pm, report=True)
    # Kept as an obstacle (so the SVEA's corridor no longer holds it), not absorbed as the SVEA.
    assert exc.value.reason == "corridor_excludes_robot"
    assert "associated_with_robot" not in {r.reason for r in exc.value.rejections}


def test_a_hazard_entirely_above_the_horizon_refuses_the_scene() -> None:
    from contracts.pipeline import ImageRegion

    hv = MODEL.horizon_v()
    hole = ImageRegion(label="hole", polygon=[(100.0, 10.0), (500.0, 10.0), (500.0, hv - 5), (100.0, hv - 5)])
    with pytest.raises(GeometryRejection) as exc:
        run(interp_with(hazards=[hole]))
    assert exc.value.reason == "unplaceable_hazard"


def test_a_hazard_drawn_past_the_horizon_is_extended_along_its_rays_not_clipped() -> None:
    import numpy as np

    from contracts.pipeline import ImageRegion
    from shared.geometry.projection import ProjectionSettings, project_region

    hv = MODEL.horizon_v()
    # Narrow at the bottom, wide above the horizon: the wide part's rays are unplaced floor.
    drop = ImageRegion(label="drop", polygon=[(300.0, 470.0), (340.0, 470.0), (490.0, hv - 30), (150.0, hv - 30)])
    ps = ProjectionSettings()
    pose = Pose(x=0.0, y=0.0, theta=0.0)
    pr, rej = project_region(MODEL, drop, 0, "hazard", pose, ps)
    assert pr is not None
    assert [r.reason for r in rej] == ["placed_along_rays:above_horizon"]
    floor, frej = project_region(MODEL, drop.model_copy(update={"label": "floor"}), 0, "floor", pose, ps)
    assert [r.reason for r in frej] == ["above_horizon_clipped"]  # floor may be clipped, hazards may not
    assert floor is not None and pr.region.area > floor.region.area
    # A floor point seen by column 180 near the robot: outside the drawn polygon there,
    # inside the rays of its unprojectable part.
    (pt,), _ = MODEL.pixels_to_floor_world(np.array([[180.0, 420.0]]), (0.0, 0.0, 0.0))
    p = shapely.Point(*pt)
    assert pr.region.covers(p) and not floor.region.covers(p)


def test_an_object_whose_base_is_hidden_behind_a_detected_chair_is_placed_behind_it_not_in_front() -> None:
    # The S1 case: a sliver of a cabinet visible above a chair, its base hidden.
    hv = MODEL.horizon_v()
    chair = box_on_floor(2.0, 0.0, width=0.6, label="chair", confidence=0.8)
    u0, v0, u1, v1 = chair.box
    sliver = SceneObject(label="cabinet", box=(u0 + 5, v0 - 10, u1 - 5, v0 + 1), confidence=None)
    assert sliver.box[3] < hv  # bottom edge above the horizon
    res = run(interp_with([chair, sliver]), report=True)
    cab = next(o for o in res.scene.obstacles if o.label == "cabinet")
    fp = to_shapely(cab.footprint)
    assert fp.bounds[0] > 1.8  # no nearer than the chair's near edge (2.0 m, minus pixel error)
    assert fp.bounds[2] > 6.0  # but anywhere behind it
    # Without the chair nothing hides its base: the whole rays, near ones included.
    alone = run(interp_with([sliver]))
    assert to_shapely(alone.obstacles[0].footprint).bounds[0] < 1.5


def test_a_person_whose_feet_are_hidden_behind_a_low_crate_is_placed_from_the_crate_outward() -> None:
    # Red-team F1: the person's visible box ends on the crate's top edge, below the
    # horizon. Taken for the floor contact, that edge put the person near 5 m; it stands
    # at 3.4 m, behind the crate, where the old scene left the floor free.
    from shared.geometry.bench import panel_box

    cam = Pose(x=0.0, y=0.0, theta=0.0)
    crate = panel_box(MODEL, cam, (2.0, 0.0), 0.8, 0.25)
    full = panel_box(MODEL, cam, (3.4, 0.0), 0.5, 1.7)
    visible = (full[0], max(0.0, full[1]), full[2], crate[1])
    assert visible[3] > MODEL.horizon_v()  # a bottom edge that could be a floor contact
    res = run(interp_with([SceneObject(label="box", box=crate, confidence=0.9),
                           SceneObject(label="person", box=visible, confidence=0.9)]), report=True)
    person = next(o for o in res.scene.obstacles if o.label == "person")
    assert person.dynamic and person.confidence is None  # placed along its rays: maximum uncertainty
    assert to_shapely(person.footprint).covers(shapely.Point(3.4, 0.0).buffer(0.2))
    assert to_shapely(person.footprint).bounds[0] > 1.8  # no nearer than the crate
    placed = [(r.index, r.reason) for r in res.rejections if r.reason.startswith("placed_along_rays")]
    assert placed == [(1, "placed_along_rays:base_occluded")]  # the crate keeps its measured contact
    # A person beside the crate, its feet in view, keeps its measured floor contact.
    beside = box_on_floor(3.4, 1.2, width=0.5, label="person", confidence=0.9)
    apart = run(interp_with([SceneObject(label="box", box=crate, confidence=0.9), beside]), report=True)
    assert not [r for r in apart.rejections if r.reason.startswith("placed_along_rays")]
    assert next(o for o in apart.scene.obstacles if o.label == "person").confidence == 0.9
