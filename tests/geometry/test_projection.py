"""Detections and regions → world-frame floor sets; reprojection error bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from contracts.pipeline import ImageRegion, Pose, SceneObject
from shared.geometry.bench import panel_box
from shared.geometry.camera import CameraCalibration, CameraModel
from shared.geometry.projection import (
    ItemRejection,
    ProjectedObstacle,
    ProjectionSettings,
    project_object,
    project_region,
)
from shared.geometry.reprojection import ReprojectionSettings, floor_jacobian, reprojection_error_m
from tests.geometry._scenes import MODEL

PS = ProjectionSettings()


def _project(obj: SceneObject, pose: Pose, model: CameraModel = MODEL, s: ProjectionSettings = PS) -> ProjectedObstacle:
    r = project_object(model, obj, 0, pose, s)
    assert isinstance(r, ProjectedObstacle), r
    return r


def _true_near_edge(model: CameraModel, x: float, y: float, width: float, pose: Pose) -> np.ndarray:
    """World bottom corners (left, right) of a panel at body (x, y) facing the camera axis."""
    body = np.array([[x, y + width / 2], [x, y - width / 2]])
    return CameraModel.body_to_world(body, (pose.x, pose.y, pose.theta))


def contact_box(model: CameraModel, x: float, y: float, width: float, height: float) -> tuple[float, float, float, float]:
    """The box an ideal detector reports for a panel at body (x, y), square to the camera
    axis: its bottom corners are the two floor-contact points."""
    bottom = np.array([[x, y + width / 2, 0.0], [x, y - width / 2, 0.0]])
    top = bottom + [0.0, 0.0, height]
    ub, _ = model.body_to_pixels(bottom)
    ut, _ = model.body_to_pixels(top)
    return (float(ub[:, 0].min()), float(ut[:, 1].min()), float(ub[:, 0].max()), float(ub[:, 1].max()))


@settings(max_examples=80, deadline=None)
@given(
    x=st.floats(1.2, 5.5), lateral=st.floats(-0.4, 0.4), width=st.floats(0.45, 0.69),
    px=st.floats(-8.0, 8.0), py=st.floats(-8.0, 8.0), th=st.floats(-math.pi, math.pi),
    jitter=st.lists(st.floats(-3.5, 3.5), min_size=4, max_size=4),
)
def test_recovered_near_edge_is_within_the_reported_reprojection_error(
    x: float, lateral: float, width: float, px: float, py: float, th: float, jitter: list[float]
) -> None:
    """Known boxes standing on the floor, projected to pixels with up to δ of box jitter,
    come back with near-edge corners within the reported error bound."""
    pose = Pose(x=px, y=py, theta=th)
    y = lateral * x
    box = contact_box(MODEL, x, y, width, 1.2)
    if box[0] < 3 or box[2] > MODEL.calibration.width - 3 or box[3] > MODEL.calibration.height - 3:
        return  # cut off by the image border: not a clean round trip
    noisy = (box[0] + jitter[0], box[1] + jitter[1], box[2] + jitter[2], box[3] + jitter[3])
    po = _project(SceneObject(label="chair", box=noisy, confidence=0.9), pose)
    truth = _true_near_edge(MODEL, x, y, width, pose)
    errs = np.linalg.norm(po.near_edge - truth, axis=1)
    # The bound is for the jitter the settings declare (δ = 0.5 + 3 px): factor 1.
    assert np.all(errs <= po.reprojection_error_m + 1e-6), (errs, po.reprojection_error_m)


def test_box_around_a_whole_panel_gives_a_conservative_near_edge() -> None:
    """A real bounding box also encloses the panel's top, which looks wider from a camera
    tilted down: the recovered near edge is longer than the contact edge and contains it."""
    pose = Pose(x=1.0, y=2.0, theta=-0.7)
    box = panel_box(MODEL, pose, (3.0, 0.4), 0.5, 1.2)
    po = _project(SceneObject(label="chair", box=box, confidence=0.9), pose)
    assert po.width_m > 0.5
    truth_body = np.array([[3.0, 0.4]])  # the panel faces the camera: check its centre line
    c = CameraModel.body_to_world(truth_body, (pose.x, pose.y, pose.theta))[0]
    assert po.footprint.buffer(po.reprojection_error_m).covers(shapely.Point(c))


def test_exact_boxes_round_trip_exactly() -> None:
    pose = Pose(x=2.0, y=-1.0, theta=0.4)
    box = contact_box(MODEL, 3.0, 0.5, 0.6, 1.0)
    po = _project(SceneObject(label="chair", box=box, confidence=0.9), pose)
    np.testing.assert_allclose(po.near_edge, _true_near_edge(MODEL, 3.0, 0.5, 0.6, pose), atol=1e-9)
    assert po.width_m == pytest.approx(0.6, abs=1e-9)


def test_footprint_extends_away_from_the_camera_by_the_class_depth() -> None:
    pose = Pose(x=0.0, y=0.0, theta=0.0)
    po = _project(SceneObject(label="cabinet", box=contact_box(MODEL, 3.0, 0.0, 0.8, 1.5), confidence=0.6), pose)
    minx, _, maxx, _ = po.footprint.bounds
    assert minx == pytest.approx(3.0, abs=1e-6)
    assert maxx - minx == pytest.approx(PS.priors.classes["cabinet"].depth_m, abs=1e-6)
    assert po.footprint.area == pytest.approx(0.8 * 0.5, rel=1e-6)


def test_footprint_is_placed_with_the_camera_pose_at_frame_time() -> None:
    frame_pose = Pose(x=4.0, y=2.0, theta=math.pi / 2)
    box = contact_box(MODEL, 2.0, 0.0, 0.5, 1.0)
    po = _project(SceneObject(label="chair", box=box, confidence=0.9), frame_pose)
    c = po.footprint.centroid
    # 2 m ahead of a robot at (4, 2) facing +y, plus half the depth.
    assert c.x == pytest.approx(4.0, abs=1e-6)
    assert c.y == pytest.approx(2.0 + 2.0 + PS.priors.classes["chair"].depth_m / 2, abs=1e-6)


def test_narrow_near_edge_is_widened_to_the_typical_minimum_never_narrowed() -> None:
    pose = Pose(x=0, y=0, theta=0)
    po = _project(SceneObject(label="person", box=contact_box(MODEL, 2.0, 0.0, 0.2, 1.7), confidence=0.9), pose)
    assert po.width_m == pytest.approx(0.2, abs=1e-6)
    _, miny, _, maxy = po.footprint.bounds
    assert maxy - miny == pytest.approx(PS.priors.classes["person"].typical_width_m[0], abs=1e-6)


def test_box_cut_off_by_the_image_bottom_reaches_toward_the_camera() -> None:
    pose = Pose(x=0, y=0, theta=0)
    h = MODEL.calibration.height
    po = _project(SceneObject(label="box", box=(280.0, 300.0, 360.0, float(h)), confidence=0.9), pose)
    assert po.truncated
    bottom_row, _ = MODEL.pixels_to_floor_body(np.array([[320.0, h - 0.5]]))
    assert po.footprint.bounds[0] == pytest.approx(bottom_row[0, 0] - PS.truncation_extension_m, abs=1e-6)


def _ray_trace(pose: Pose, u0: float, u1: float) -> shapely.Polygon:
    """Floor points within range seen by image columns [u0, u1] (sampled densely)."""
    us = np.linspace(u0, u1, 9)
    vs = np.linspace(MODEL.horizon_v() + 2.0, MODEL.calibration.height - 0.5, 60)
    uv = np.array([(u, v) for u in us for v in vs])
    pts, ok = MODEL.pixels_to_floor_world(uv, (pose.x, pose.y, pose.theta))
    return shapely.MultiPoint(pts[ok])


def test_object_whose_bottom_is_above_the_horizon_is_placed_along_its_viewing_rays() -> None:
    hv = MODEL.horizon_v()
    pose = Pose(x=1.0, y=-0.5, theta=0.4)
    r = project_object(MODEL, SceneObject(label="lamp", box=(300.0, hv - 80, 340.0, hv - 20), confidence=0.9), 0, pose, PS)
    assert isinstance(r, ProjectedObstacle)
    assert r.placed_along_rays == "above_horizon"
    assert r.confidence is None  # maximum perception uncertainty, whatever the model said
    # The footprint covers every floor point those columns see within range.
    assert r.footprint.buffer(1e-6).covers(_ray_trace(pose, 300.0, 340.0))


def test_object_beyond_the_projection_range_is_placed_along_its_viewing_rays() -> None:
    hv = MODEL.horizon_v()
    pose = Pose(x=0, y=0, theta=0)
    r = project_object(MODEL, SceneObject(label="chair", box=(300.0, hv - 10, 310.0, hv + 3), confidence=0.9), 0, pose, PS)
    assert isinstance(r, ProjectedObstacle)
    assert r.placed_along_rays == "beyond_max_range"
    # It stands at least as far as its bottom row allows: the far end of its rays within range.
    assert MODEL.calibration.max_range_m - 1.0 < r.range_m < MODEL.calibration.max_range_m
    # ... and reaches the range limit, where its rays leave the projected floor.
    assert r.footprint.bounds[2] > MODEL.calibration.max_range_m - 0.1
    assert r.footprint.area > 0.01


def test_implausible_width_is_fatal() -> None:
    pose = Pose(x=0, y=0, theta=0)
    r = project_object(MODEL, SceneObject(label="chair", box=contact_box(MODEL, 2.5, 0.0, 2.5, 1.0)), 0, pose, PS)
    assert isinstance(r, ItemRejection)
    assert r.reason == "footprint_implausible" and r.fatal


def test_region_entirely_above_the_horizon_is_rejected() -> None:
    hv = MODEL.horizon_v()
    reg = ImageRegion(label="floor", polygon=[(0.0, 10.0), (600.0, 10.0), (600.0, hv - 5), (0.0, hv - 5)])
    pr, rej = project_region(MODEL, reg, 0, "floor", Pose(x=0, y=0, theta=0), PS)
    assert pr is None
    assert [r.reason for r in rej] == ["above_horizon"]


def test_region_points_above_the_horizon_are_clipped_with_a_reason() -> None:
    hv = MODEL.horizon_v()
    reg = ImageRegion(label="floor", polygon=[(0.0, 479.0), (639.0, 479.0), (639.0, hv - 40), (0.0, hv - 40)])
    pr, rej = project_region(MODEL, reg, 2, "floor", Pose(x=1.0, y=1.0, theta=0.3), PS)
    assert pr is not None
    assert [r.reason for r in rej] == ["above_horizon_clipped"]
    assert rej[0].index == 2
    coords = shapely.get_coordinates(pr.region)
    assert np.all(np.isfinite(coords))
    assert np.hypot(coords[:, 0] - 1.0, coords[:, 1] - 1.0).max() <= MODEL.calibration.max_range_m + 1e-6


def test_region_projection_matches_pointwise_homography() -> None:
    reg = ImageRegion(label="floor", polygon=[(100.0, 470.0), (540.0, 470.0), (500.0, 300.0), (140.0, 300.0)])
    pose = Pose(x=0.5, y=-0.5, theta=-0.2)
    pr, rej = project_region(MODEL, reg, 0, "floor", pose, PS)
    assert pr is not None and rej == []
    pts, ok = MODEL.pixels_to_floor_world(np.array(reg.polygon), (pose.x, pose.y, pose.theta))
    assert ok.all()
    expected = shapely.Polygon(pts)
    assert pr.region.symmetric_difference(expected).area < 1e-9


def test_self_intersecting_hazard_is_repaired_to_a_superset() -> None:
    bowtie = ImageRegion(label="stairs", polygon=[(100.0, 470.0), (300.0, 300.0), (300.0, 470.0), (100.0, 300.0)])
    pr, rej = project_region(MODEL, bowtie, 0, "hazard", Pose(x=0, y=0, theta=0), PS)
    assert pr is not None and not [r for r in rej if r.fatal]
    assert pr.region.is_valid


def test_zero_area_region_is_fatal_degenerate() -> None:
    line = ImageRegion(label="floor", polygon=[(100.0, 470.0), (200.0, 400.0), (300.0, 330.0)])
    pr, rej = project_region(MODEL, line, 0, "floor", Pose(x=0, y=0, theta=0), PS)
    assert pr is None and rej[0].reason == "degenerate_polygon" and rej[0].fatal


# -- reprojection -------------------------------------------------------------------------


def test_reprojection_error_grows_with_range_and_near_the_horizon() -> None:
    hv = MODEL.horizon_v()
    rows = np.array([470.0, 400.0, 330.0, hv + 40, hv + 20])
    e = reprojection_error_m(MODEL, np.column_stack([np.full_like(rows, 320.0), rows]), ReprojectionSettings())
    assert np.all(np.diff(e) > 0)
    # Shallow view: tens of centimetres for a few pixels.
    assert e[-1] > 10 * e[0]


def test_reprojection_error_grows_with_box_jitter() -> None:
    uv = np.array([[320.0, 400.0]])
    small = reprojection_error_m(MODEL, uv, ReprojectionSettings(box_jitter_px=1.0))
    large = reprojection_error_m(MODEL, uv, ReprojectionSettings(box_jitter_px=5.0))
    assert large[0] > small[0]


def test_floor_jacobian_matches_finite_differences() -> None:
    uv = np.array([[200.0, 420.0], [500.0, 330.0]])
    J = floor_jacobian(MODEL, uv)
    eps = 1e-4
    for k in range(2):
        for j in range(2):
            d = np.zeros(2)
            d[j] = eps
            a, _ = MODEL.pixels_to_floor_body(uv[k] + d)
            b, _ = MODEL.pixels_to_floor_body(uv[k] - d)
            np.testing.assert_allclose(J[k][:, j], (a[0] - b[0]) / (2 * eps), rtol=1e-5, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(u=st.floats(10, 630), v=st.floats(260, 475), du=st.floats(-3.5, 3.5), dv=st.floats(-3.5, 3.5))
def test_reprojection_bound_covers_every_pixel_in_the_uncertainty_square(u: float, v: float, du: float, dv: float) -> None:
    e = reprojection_error_m(MODEL, np.array([[u, v]]), ReprojectionSettings())[0]
    a, ok_a = MODEL.pixels_to_floor_body(np.array([[u, v]]))
    b, ok_b = MODEL.pixels_to_floor_body(np.array([[u + du, v + dv]]))
    if not (ok_a[0] and ok_b[0] and math.isfinite(e)):
        return
    assert np.linalg.norm(a[0] - b[0]) <= e + 1e-9


def test_distorted_camera_projects_objects_consistently() -> None:
    cam = CameraModel(CameraCalibration(distortion=(-0.15, 0.02, 0.0, 0.0)))
    pose = Pose(x=0, y=0, theta=0)
    box = contact_box(cam, 2.5, 0.6, 0.5, 1.0)
    po = _project(SceneObject(label="chair", box=box, confidence=0.9), pose, model=cam)
    # Distortion bends the bottom edge: its corners sit on different rows, the box takes
    # the lower one; the error stays within the reported bound.
    truth = _true_near_edge(cam, 2.5, 0.6, 0.5, pose)
    assert np.linalg.norm(po.near_edge - truth, axis=1).max() < max(0.05, po.reprojection_error_m)


def test_a_narrow_partly_occluded_detection_is_widened_not_rejected() -> None:
    pose = Pose(x=0, y=0, theta=0)
    r = project_object(MODEL, SceneObject(label="cabinet", box=contact_box(MODEL, 2.5, 0.0, 2.5, 0.05)), 0, pose, PS)
    assert not isinstance(r, ItemRejection)
    assert r.footprint.area >= 0.3 * 0.4  # at least the cabinet's typical width x depth
