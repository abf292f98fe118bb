"""Inflation (paper eq. 4) and the sound offsets reused by the reach gate."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from contracts.pipeline import Obstacle, Polygon, Pose
from shared.geometry.inflation import (
    InflationSettings,
    erode_polygon,
    inflate_polygon,
    inflate_polygons,
    inflation_terms,
    localization_radius,
    motion_radius,
    perception_radius,
)

S = InflationSettings()


@st.composite
def star_polygons(draw: st.DrawFn) -> shapely.Polygon:
    """Random simple (star-shaped, possibly very non-convex) polygons."""
    n = draw(st.integers(3, 24))
    angles = sorted(draw(st.lists(st.floats(0.0, 2 * math.pi, exclude_max=True), min_size=n, max_size=n, unique=True)))
    radii = draw(st.lists(st.floats(0.1, 3.0), min_size=n, max_size=n))
    cx, cy = draw(st.floats(-5, 5)), draw(st.floats(-5, 5))
    # Vertices on a picometre grid: GEOS divides by zero on subnormal coordinates
    # (|x| < 2.2e-308 m, e.g. r·sin(1e-309)) and numpy reports it as a RuntimeWarning,
    # an error here. The grown set is still sound (checked over 6000 examples with the
    # warning ignored); geometry projected from camera pixels never has such coordinates.
    poly = shapely.Polygon([(round(cx + r * math.cos(a), 12), round(cy + r * math.sin(a), 12))
                            for a, r in zip(angles, radii, strict=True)])
    if not poly.is_valid or poly.area < 1e-3:
        poly = shapely.make_valid(poly).convex_hull
    if not isinstance(poly, shapely.Polygon) or poly.area < 1e-3:
        poly = shapely.box(cx, cy, cx + 1.0, cy + 0.5)
    return poly


def _boundary_samples(poly: shapely.Polygon, k: int = 64) -> np.ndarray:
    ring = poly.exterior
    return np.array([ring.interpolate(t, normalized=True).coords[0] for t in np.linspace(0, 1, k, endpoint=False)])


@settings(max_examples=150, deadline=None)
@given(poly=star_polygons(), r=st.floats(0.01, 2.0), seed=st.integers(0, 2**31 - 1), quad_segs=st.integers(1, 8))
def test_inflated_set_contains_every_point_within_r(poly: shapely.Polygon, r: float, seed: int, quad_segs: int) -> None:
    grown = inflate_polygon(poly, r, quad_segs)
    assert isinstance(grown, shapely.Polygon), (poly.wkt, r, quad_segs)
    assert grown.covers(poly)
    # Exact: the grown set's boundary is at least r from the raw set everywhere.
    assert poly.distance(grown.exterior) >= r * (1 - 1e-9)
    # Sampled: boundary points pushed r in random directions stay inside.
    rng = np.random.default_rng(seed)
    pts = _boundary_samples(poly)
    ang = rng.uniform(0, 2 * math.pi, len(pts))
    moved = pts + r * np.column_stack([np.cos(ang), np.sin(ang)])
    assert shapely.covers(grown, shapely.points(moved)).all()


@settings(max_examples=150, deadline=None)
@given(poly=star_polygons(), r=st.floats(0.01, 1.0), seed=st.integers(0, 2**31 - 1), quad_segs=st.integers(1, 8))
def test_eroded_set_keeps_a_disc_of_r_inside_the_original(poly: shapely.Polygon, r: float, seed: int, quad_segs: int) -> None:
    inner = erode_polygon(poly, r, quad_segs)
    if inner.is_empty:
        return
    assert poly.covers(inner)
    assert poly.boundary.distance(inner) >= r * (1 - 1e-9)
    rng = np.random.default_rng(seed)
    pts = shapely.get_coordinates(inner)
    ang = rng.uniform(0, 2 * math.pi, len(pts))
    moved = pts + r * np.column_stack([np.cos(ang), np.sin(ang)])
    assert shapely.covers(poly, shapely.points(moved)).all()


@settings(max_examples=60, deadline=None)
@given(polys=st.lists(star_polygons(), min_size=1, max_size=6), r=st.floats(0.0, 1.5))
def test_batch_inflation_matches_single_inflation(polys: list[shapely.Polygon], r: float) -> None:
    batch = inflate_polygons(polys, [r] * len(polys))
    for p, b in zip(polys, batch, strict=True):
        assert b.covers(p)
        assert b.symmetric_difference(inflate_polygon(p, r)).area < 1e-9


def test_inflation_never_shrinks_and_refuses_negative_radius() -> None:
    sq = shapely.box(0, 0, 1, 1)
    assert inflate_polygon(sq, 0.0).equals(sq)
    with pytest.raises(ValueError):
        inflate_polygon(sq, -0.1)
    with pytest.raises(ValueError):
        erode_polygon(sq, math.nan)


def test_inflate_accepts_contract_polygons() -> None:
    p = Polygon(exterior=[(0, 0), (1, 0), (1, 1)])
    assert inflate_polygon(p, 0.2).area > 0.5


# -- the terms ----------------------------------------------------------------------------


def test_equal_confidence_different_reprojection_error_gives_different_radius() -> None:
    # The paper's point: confidence alone cannot size the buffer.
    near, far = perception_radius(0.87, 0.02, S), perception_radius(0.87, 0.30, S)
    assert far > near + 0.25


@given(a=st.floats(0, 1), b=st.floats(0, 1), e=st.floats(0, 2))
def test_perception_radius_decreases_with_confidence(a: float, b: float, e: float) -> None:
    lo, hi = sorted((a, b))
    assert perception_radius(lo, e, S) >= perception_radius(hi, e, S)
    if hi - lo > 1e-6:
        assert perception_radius(lo, e, S) > perception_radius(hi, e, S)


@given(a=st.floats(0, 1), e1=st.floats(0, 2), e2=st.floats(0, 2))
def test_perception_radius_increases_with_reprojection_error(a: float, e1: float, e2: float) -> None:
    lo, hi = sorted((e1, e2))
    assert perception_radius(a, hi, S) >= perception_radius(a, lo, S)
    if hi - lo > 1e-6:
        assert perception_radius(a, hi, S) > perception_radius(a, lo, S)


@given(e=st.floats(0, 2), a=st.floats(0, 1))
def test_missing_confidence_is_maximum_perception_uncertainty(e: float, a: float) -> None:
    assert perception_radius(None, e, S) == perception_radius(0.0, e, S)
    assert perception_radius(None, e, S) >= perception_radius(a, e, S)


def test_perception_radius_refuses_unbounded_error() -> None:
    with pytest.raises(ValueError):
        perception_radius(0.9, math.inf, S)


def _obstacle(source: str = "perception", dynamic: bool = False, confidence: float | None = 0.8) -> Obstacle:
    return Obstacle(
        obstacle_id="o", label="chair", source=source, footprint=Polygon(exterior=[(2, 0), (2.5, 0), (2.5, 0.5)]),
        dynamic=dynamic, confidence=confidence, reprojection_error_m=0.05, range_m=2.0, observed_at=10.0,
    )


def test_camera_pose_uncertainty_enters_the_other_robots_localization_term() -> None:
    # Rule 5: an obstacle seen by the Go2 and used for the SVEA carries the Go2's pose
    # uncertainty at frame time, heading error times range included.
    certain = Pose(x=0, y=0, theta=0)
    shaky = Pose(x=0, y=0, theta=0, sigma_xy=0.1, sigma_theta=0.05)
    kw = dict(r_robot=0.3, v_max=1.0, lever_arm_m=3.0, now=10.2, s=S)
    t_certain = inflation_terms(_obstacle(), camera_pose=certain, **kw)
    t_shaky = inflation_terms(_obstacle(), camera_pose=shaky, **kw)
    assert t_shaky.r_loc == pytest.approx(t_certain.r_loc + S.k_sigma * (0.1 + 0.05 * 3.0))
    assert t_shaky.r_safe > t_certain.r_safe
    # Map obstacles were not placed by the camera: they are where the map says (the
    # verified robot's own σ is in its tube's initial set, counted once: noise budget).
    t_map = inflation_terms(_obstacle(source="map", confidence=1.0), camera_pose=shaky, **kw)
    assert t_map.r_loc == 0.0
    assert t_map.r_perc == 0.0


def test_localization_radius_grows_with_heading_sigma_times_range() -> None:
    cam = Pose(x=0, y=0, theta=0, sigma_theta=0.02)
    assert localization_radius(cam, 6.0, S) > localization_radius(cam, 1.0, S)
    assert localization_radius(None, 6.0, S) == 0.0


def test_dynamic_obstacles_grow_with_scene_age_plus_horizon() -> None:
    assert motion_radius(False, 10.0, 10.5, S) == 0.0
    assert motion_radius(True, 10.0, 10.5, S) == pytest.approx(1.5 * (0.5 + S.horizon_s))
    with_horizon = S.model_copy(update={"horizon_s": 1.5})
    assert motion_radius(True, 10.0, 10.5, with_horizon) == pytest.approx(1.5 * (0.5 + 1.5))
    t = inflation_terms(
        _obstacle(dynamic=True), r_robot=0.3, v_max=1.0, camera_pose=Pose(x=0, y=0, theta=0),
        lever_arm_m=2.0, now=10.5, s=S,
    )
    assert t.r_motion == pytest.approx(1.5 * (0.5 + S.horizon_s))
    assert t.r_delay == 0.0  # the delay motion is the reach gate's initial set (noise budget)
    delayed = inflation_terms(_obstacle(dynamic=True), r_robot=0.3, v_max=1.0, camera_pose=Pose(x=0, y=0, theta=0),
                              lever_arm_m=2.0, now=10.5, s=S.model_copy(update={"pipeline_delay_s": 0.2}))
    assert delayed.r_delay == pytest.approx(1.0 * 0.2)
    assert t.r_margin == pytest.approx(0.05)
    assert t.r_safe == pytest.approx(t.r_robot + t.r_loc + t.r_perc + t.r_delay + t.r_margin + t.r_motion)
