"""The faster gate-3 code paths give the results of the plain computations they replace.

Each test compares a fast path of `shared.geometry` (memos, vectorised passes, the
incremental memory-horizon union, the sorted detour search) with a straightforward
reference written here, on random inputs, and fails if one result differs.
"""

from __future__ import annotations

import gc

import numpy as np
import pytest
import shapely

from shared.geometry import goal as G
from shared.geometry.inflation import erode_polygon, inflate_polygons, inflate_polygons_memo
from shared.geometry.occlusion import occlusion_shadows
from shared.geometry.polygons import (
    GeometryMemo,
    cached_contracts,
    disc,
    polygon_contract,
    polygon_contracts,
    to_shapely,
    to_shapely_many,
)
from shared.geometry.world_model import _Horizon

RNG_SEEDS = range(3)


def _reference_shadow(footprint: shapely.Polygon, eye: tuple[float, float], reach: float) -> shapely.Polygon:
    pts = shapely.get_coordinates(footprint)
    e = np.asarray(eye)
    d = pts - e
    n = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    far = e + d / n[:, None] * (n[:, None] + reach)
    return shapely.MultiPoint(np.vstack([pts, far])).convex_hull


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_vectorised_shadows_are_the_hulls_of_each_footprint(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        fps = []
        for _ in range(int(rng.integers(1, 10))):
            c = rng.uniform(-6, 6, 2)
            fps.append(shapely.Polygon() if rng.random() < 0.1 else shapely.box(*c, *(c + rng.uniform(0.1, 2, 2))))
        eye, reach = tuple(rng.uniform(-1, 1, 2)), float(rng.uniform(1, 9))
        for f, got in zip(fps, occlusion_shadows(fps, eye, reach), strict=True):
            want = shapely.Polygon() if f.is_empty else _reference_shadow(f, eye, reach)
            assert got.equals_exact(want, 0.0)


def test_contracts_of_many_polygons_equal_one_by_one_with_holes():
    rng = np.random.default_rng(1)
    for _ in range(300):
        polys = []
        for _ in range(int(rng.integers(1, 6))):
            c = rng.uniform(-5, 5, 2)
            g = shapely.Point(*c).buffer(rng.uniform(0.5, 2), quad_segs=int(rng.integers(1, 5)))
            for _ in range(int(rng.integers(0, 3))):
                g = g.difference(shapely.Point(*(c + rng.uniform(-0.5, 0.5, 2))).buffer(0.1))
            if isinstance(g, shapely.Polygon):
                polys.append(g)
        want = []
        for p in polys:  # the plain export: every ring read on its own
            ext = shapely.get_coordinates(p.exterior)[:-1]
            holes = [list(map(tuple, shapely.get_coordinates(r)[:-1].tolist())) for r in p.interiors]
            want.append((list(map(tuple, ext.tolist())), holes))
        got = polygon_contracts(polys)
        assert [(c.exterior, c.holes) for c in got] == want
        assert [polygon_contract(p) for p in polys] == got


@pytest.mark.parametrize("bad", [[shapely.Polygon()], [shapely.box(0, 0, 1, 1), shapely.Polygon(),
                                                        shapely.box(0, 0, 3, 3).difference(shapely.box(1, 1, 2, 2))]])
def test_exporting_an_empty_polygon_is_refused(bad):
    from shared.geometry.polygons import DegeneratePolygon

    with pytest.raises(DegeneratePolygon):
        polygon_contracts(bad)


def test_a_disc_is_the_buffer_of_its_centre_vertex_for_vertex():
    rng = np.random.default_rng(2)
    for _ in range(2000):
        x, y = rng.uniform(-50, 50, 2)
        r, q = float(rng.choice([0.3, 0.33, 0.5125, 7.0])), int(rng.choice([1, 2, 4, 16]))
        assert disc(x, y, r, q).equals_exact(shapely.Point(x, y).buffer(r, quad_segs=q), 0.0)


def test_an_erosion_wider_than_the_region_is_empty_and_others_unchanged():
    thin = shapely.box(0, 0, 10, 0.5)
    assert erode_polygon(thin, 0.25).is_empty  # no disc of radius 0.25·f fits in 0.5 m
    assert shapely.buffer(thin, -0.25 * 1.1, quad_segs=4).is_empty
    wide = shapely.box(0, 0, 10, 2)
    assert erode_polygon(wide, 0.25).equals_exact(
        shapely.buffer(wide, -(0.25 / np.cos(3 * np.pi / 32) * (1 + 1e-9) + 1e-9), quad_segs=4, join_style="round"), 0.0)


def test_the_memo_forgets_a_geometry_that_dies_and_never_serves_a_reused_id():
    memo = GeometryMemo(per_geometry=2)
    g = shapely.box(0, 0, 1, 1)
    assert memo.get(g, "a", lambda: 1) == 1
    assert memo.get(g, "a", lambda: 2) == 1  # remembered
    memo.put(g, "b", 3)
    memo.put(g, "c", 4)
    assert memo.lookup(g, "a") is None  # only the newest two keys stay
    assert len(memo) == 1
    del g
    gc.collect()
    assert len(memo) == 0
    h = shapely.box(0, 0, 2, 2)
    assert memo.lookup(h, "b") is None


def test_memoised_dilations_and_contracts_are_the_computed_ones():
    rng = np.random.default_rng(3)
    polys = [shapely.box(*(c := rng.uniform(0, 9, 2)), *(c + 0.5)) for _ in range(12)]
    radii = rng.uniform(0.3, 0.9, 12)
    keep = [i % 2 == 0 for i in range(12)]
    first = inflate_polygons_memo(polys, radii, 4, keep)
    again = inflate_polygons_memo(polys, radii, 4, keep)
    plain = inflate_polygons(polys, radii, 4)
    for a, b, p, k in zip(first, again, plain, keep, strict=True):
        assert a.equals_exact(p, 0.0) and b.equals_exact(p, 0.0)
        assert (a is b) == k  # only the kept ones are reused
    assert cached_contracts(first, keep) == polygon_contracts(plain)
    assert cached_contracts(first, keep) == polygon_contracts(plain)


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_the_incremental_horizon_union_is_the_union_of_what_it_holds(seed):
    rng = np.random.default_rng(seed)
    h = _Horizon(1.0)
    t = 0.0
    twins = []
    for step in range(250):
        t += float(rng.choice([0.1, 0.1, 0.1, 0.5, 2.5]))
        if rng.random() < 0.9:
            c = rng.uniform(-5, 5, 2)
            h.add(t, shapely.box(*c, *(c + rng.uniform(0.5, 3, 2))))
        if rng.random() < 0.05:
            twins.append(h.copy())
        h.drop_until(t - 8.0)
        assert all(b.start + 1.0 >= t - 8.0 for b in h.buckets)
        if step % 5 == 0:
            naive = shapely.union_all([b.region for b in h.buckets]) if h.buckets else shapely.Polygon()
            assert naive.symmetric_difference(h.union()).area < 1e-9
    for tw in twins:  # a twin is unaffected by what the original did later
        naive = shapely.union_all([b.region for b in tw.buckets]) if tw.buckets else shapely.Polygon()
        assert naive.symmetric_difference(tw.union()).area < 1e-9


def _reference_waypoint(start, target, free):
    """The plain detour search: every corner tested, then the shortest valid one."""
    corners = []
    for g in free.plus:
        xy = shapely.get_coordinates(g)[:-1:G._DETOUR_STRIDE]
        d = xy - xy.mean(axis=0)
        n = np.linalg.norm(d, axis=1, keepdims=True)
        corners.append(xy + G._DETOUR_OFFSET * d / np.where(n > 1e-9, n, 1.0))
    cand = np.concatenate(corners)
    ok = [free.point_ok(tuple(p)) and free.segment_ok(start, tuple(p)) and free.segment_ok(target, tuple(p))
          for p in cand.tolist()]
    good = cand[np.array(ok, dtype=bool)]
    if not len(good):
        return None
    length = np.hypot(*(good - start).T) + np.hypot(*(good - target).T)
    w = good[int(np.argmin(length))]
    return [start, (float(w[0]), float(w[1])), target]


def test_the_sorted_detour_search_finds_the_shortest_valid_corner():
    rng = np.random.default_rng(11)
    found = 0
    for _ in range(250):
        obs = [shapely.box(*(c := rng.uniform(0.5, 9, 2)), *(c + rng.uniform(0.2, 1.2, 2)))
               for _ in range(int(rng.integers(1, 14)))]
        corridor = erode_polygon(shapely.box(0, 0, 10, 8).difference(shapely.union_all(obs)), 0.3)
        free = G._FreeSet(corridor, inflate_polygons(obs, list(rng.uniform(0.3, 0.9, len(obs)))))
        s, t = tuple(rng.uniform(0, 10, 2)), tuple(rng.uniform(0, 10, 2))
        want = _reference_waypoint(s, t, free)
        assert G._one_waypoint(s, t, free) == want
        found += want is not None
    assert found > 20  # the comparison saw real detours


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_many_contract_polygons_become_the_shapely_polygons_one_by_one_gives(seed: int) -> None:
    from contracts.pipeline import Polygon

    rng = np.random.default_rng(seed)
    polys = []
    for k in range(20):
        ext = [tuple(p) for p in (rng.uniform(-5, 5, 2) + rng.normal(0, 1, (int(rng.integers(3, 9)), 2))).tolist()]
        holes = [[(0.1, 0.1), (0.2, 0.1), (0.2, 0.2)]] if k % 5 == 0 else []
        polys.append(Polygon(exterior=ext, holes=holes))
    polys.append(Polygon(exterior=[(0, 0), (1, 0), (1, 1), (0, 0)], holes=[]))  # given closed already
    got = to_shapely_many(polys)
    assert len(got) == len(polys)
    for g, p in zip(got, polys, strict=True):
        want = to_shapely(p)
        assert g.geom_type == want.geom_type
        np.testing.assert_array_equal(shapely.get_coordinates(g), shapely.get_coordinates(want))
        assert shapely.get_num_interior_rings(g) == shapely.get_num_interior_rings(want)
