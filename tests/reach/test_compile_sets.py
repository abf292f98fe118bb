"""The gate compiles every robot's obstacles and corridor at every new scene with a few
vectorised shapely calls: the same segments, owners, boxes and offsets, bit for bit, as
the polygon-by-polygon compilation it replaced (kept for other inputs:
`_compile_obstacles_loop`), and the same refusals."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon

from shared.reach import ReachInputError, compile_corridor, compile_obstacles
from shared.reach.predicates import (
    _compile_obstacles_loop,
    _make_segments,
    _ring_segments,
    _rings_of,
)

reference_compile_obstacles = _compile_obstacles_loop


def _random_polygons(seed: int) -> list[Polygon | MultiPolygon]:
    rng = np.random.default_rng(seed)
    out: list[Polygon | MultiPolygon] = []
    for _ in range(12):
        c = rng.uniform(-20, 20, 2)
        kind = rng.integers(4)
        if kind == 0:  # a convex hull of random points
            out.append(shapely.MultiPoint(c + rng.normal(0, 1, (9, 2))).convex_hull)
        elif kind == 1:  # inflated, as the geometry gate's unsafe sets are
            out.append(shapely.box(*c, *(c + rng.uniform(0.1, 2, 2))).buffer(rng.uniform(0.05, 0.5)))
        elif kind == 2:  # with a hole, and a repeated vertex (a zero-length edge)
            outer = shapely.box(*(c - 2), *(c + 2))
            hole = [tuple(c - 1), tuple(c - 1), (c[0] + 1, c[1] - 1), tuple(c + 1), (c[0] - 1, c[1] + 1)]
            out.append(Polygon(outer.exterior.coords, [hole]))
        else:  # two parts
            out.append(MultiPolygon([shapely.box(*c, *(c + 1)), shapely.box(*(c + 3), *(c + 4))]))
    return out


def _assert_same(got, want) -> None:  # type: ignore[no-untyped-def]
    assert got.count == want.count
    for name in ("lo", "hi", "seg_start"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    for name in ("mid", "half", "normal", "lo", "hi", "a", "b", "owner"):
        np.testing.assert_array_equal(getattr(got.seg, name), getattr(want.seg, name), err_msg=f"seg.{name}")


@pytest.mark.parametrize("seed", range(6))
def test_obstacles_compile_to_the_reference_segments(seed: int) -> None:
    polygons = _random_polygons(seed)
    _assert_same(compile_obstacles(polygons), reference_compile_obstacles(polygons))


@pytest.mark.parametrize("seed", range(6))
def test_a_corridor_compiles_to_the_reference_segments(seed: int) -> None:
    region = shapely.unary_union(_random_polygons(seed))
    got = compile_corridor(region)
    rings = _rings_of(region, "geom")
    a, b = _ring_segments(rings)
    want = _make_segments(a, b, np.zeros(a.shape[0], dtype=np.int64))
    for name in ("mid", "half", "normal", "lo", "hi", "a", "b", "owner"):
        np.testing.assert_array_equal(getattr(got.seg, name), getattr(want, name), err_msg=name)
    pts = np.concatenate(rings)
    np.testing.assert_array_equal(got.lo, pts.min(0))
    np.testing.assert_array_equal(got.hi, pts.max(0))
    assert got.area == region.area


@pytest.mark.parametrize(("bad", "expected"), [
    (Polygon(), "a non-empty polygon"),
    (Polygon([(0, 0), (2, 2), (2, 0), (0, 2)]), "a valid polygon"),  # a bow tie
])
def test_a_bad_obstacle_is_refused_by_its_index_as_before(bad: Polygon, expected: str) -> None:
    polygons = [shapely.box(0, 0, 1, 1), bad]
    with pytest.raises(ReachInputError) as got:
        compile_obstacles(polygons)
    with pytest.raises(ReachInputError) as want:
        reference_compile_obstacles(polygons)
    assert str(got.value) == str(want.value)
    assert "polygons[1]" in str(got.value) and expected in str(got.value)
