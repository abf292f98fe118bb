"""Predicates cross-checked against shapely: the engine is never safe where shapely says unsafe."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import MultiPolygon, Point, Polygon, box

from shared.reach import (
    CompiledObstacles,
    ReachInputError,
    Tube,
    Zonotope,
    compile_corridor,
    compile_obstacles,
    eta_cor,
    eta_int,
    eta_obs,
    polygon_vertices,
    sets_intersect_sets,
)
from shared.reach.bench import lp_intersects


def _tube(c: np.ndarray, G: np.ndarray, t0: np.ndarray | None = None) -> Tube:
    """Tube from (B, N, 2) centers / (B, N, 2, m) generators (3-D part is a dummy)."""
    B, N = c.shape[:2]
    t0 = np.asarray(np.arange(N) * 0.1 if t0 is None else t0, dtype=np.float64)
    return Tube(
        t0=t0,
        t1=t0 + 0.1,
        centers=np.zeros((B, N, 3)),
        generators=np.zeros((B, N, 3, 1)),
        pos_centers=c,
        pos_generators=G,
        inputs=np.zeros((B, 2)),
    )


def _random_sets(
    rng: np.random.Generator, P: int, m: int, spread: float, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    c = rng.uniform(-spread, spread, size=(P, 2))
    G = rng.normal(scale=scale, size=(P, 2, m))
    G[rng.uniform(size=P) < 0.1, :, 1:] = 0.0  # some degenerate (segment) sets
    return c, G


def _shapely_sets(c: np.ndarray, G: np.ndarray) -> list:
    out = []
    for v in polygon_vertices(Zonotope(c, G)):
        p = Polygon(v)
        out.append(p if p.is_valid and p.area > 0 else Polygon(v).convex_hull)
    return out


def _nonconvex_obstacle(rng: np.random.Generator) -> Polygon:
    cx, cy = rng.uniform(-3, 3, size=2)
    outer = Polygon([(cx, cy), (cx + 2, cy), (cx + 2, cy + 2), (cx + 1, cy + 0.6), (cx, cy + 2)])
    return (
        outer.difference(box(cx + 1.5, cy + 0.2, cx + 1.8, cy + 0.5))
        if rng.uniform() < 0.5
        else outer
    )


def test_eta_obs_never_misses_a_shapely_intersection(rng: np.random.Generator) -> None:
    disagreements = 0
    for _ in range(40):
        polys = [_nonconvex_obstacle(rng) for _ in range(3)] + [
            box(*rng.uniform(-3, 3, 2), *rng.uniform(3, 4, 2))
        ]
        obs = compile_obstacles(polys)
        c, G = _random_sets(rng, 60, 5, 5.0, 0.3)
        res = eta_obs(_tube(c[:, None], G[:, None]), obs)
        for i, z in enumerate(_shapely_sets(c, G)):
            hits = [j for j, p in enumerate(polys) if p.intersects(z)]
            if hits:
                assert not res.ok[i], (
                    "engine says safe while shapely says the set meets an obstacle"
                )
                assert res.index[i] == min(hits) or polys[res.index[i]].distance(z) < 1e-7
            elif not res.ok[i]:
                # only allowed when the set is within tolerance of the obstacle
                assert min(p.distance(z) for p in polys) < 1e-7
                disagreements += 1
    assert disagreements < 5


def test_eta_obs_near_touching_sets_count_as_hits() -> None:
    obs = compile_obstacles([box(1.0, -1.0, 2.0, 1.0)])
    G = np.array([[[0.5, 0.0], [0.0, 0.5]]])
    for gap, expect_ok in [(1e-6, True), (0.0, False), (-1e-6, False), (1e-12, False)]:
        c = np.array([[0.5 - gap, 0.0]])
        res = eta_obs(_tube(c[:, None], G[:, None]), obs)
        assert bool(res.ok[0]) is expect_ok, gap


def test_eta_obs_detects_a_set_inside_an_obstacle_and_none_inside_its_hole() -> None:
    ring = box(-2, -2, 2, 2).difference(box(-1, -1, 1, 1))
    obs = compile_obstacles([ring])
    G = np.array([[[0.2, 0.0], [0.0, 0.2]]] * 3)
    c = np.array([[0.0, 0.0], [1.5, 0.0], [0.95, 0.0]])  # in the hole, inside the ring, touching
    res = eta_obs(_tube(c[:, None], G[:, None]), obs)
    assert res.ok.tolist() == [True, False, False]


def test_eta_cor_matches_shapely_containment_in_nonconvex_corridors_with_holes(
    rng: np.random.Generator,
) -> None:
    outer = Polygon([(0, 0), (10, 0), (10, 10), (6, 10), (6, 4), (0, 4)])
    corridor = outer.difference(box(2, 1, 3, 2)).difference(Point(8, 7).buffer(0.8))
    multi = MultiPolygon([box(0, 0, 3, 3), box(4, 0, 7, 3).difference(box(5, 1, 6, 2))])
    for geom in (corridor, multi):
        cor = compile_corridor(geom)
        c, G = _random_sets(rng, 1500, 4, 6.0, 0.25)
        c += 4.0
        res = eta_cor(_tube(c[:, None], G[:, None]), cor)
        for i, z in enumerate(_shapely_sets(c, G)):
            inside = geom.contains(z)
            if not inside:
                assert not res.ok[i], (
                    "engine says contained while shapely says it leaves the corridor"
                )
            elif not res.ok[i]:
                assert (
                    geom.exterior.distance(z) < 1e-7
                    if isinstance(geom, Polygon)
                    else geom.boundary.distance(z) < 1e-7
                )


def test_a_set_straddling_two_convex_pieces_is_contained_in_their_union() -> None:
    # union of two touching boxes is one L-shaped polygon; a set across the seam is inside
    geom = box(0, 0, 2, 1).union(box(1, 0, 2, 3))
    cor = compile_corridor(geom)
    c = np.array([[[1.5, 0.9]]])
    G = np.array([[[[0.3, 0.0], [0.0, 0.3]]]])
    assert eta_cor(_tube(c, G), cor).ok[0]


def test_set_set_intersection_agrees_with_lp(rng: np.random.Generator) -> None:
    c1, G1 = _random_sets(rng, 300, 4, 1.0, 0.4)
    c2, G2 = _random_sets(rng, 300, 5, 1.0, 0.4)
    ours = sets_intersect_sets(c1, G1, c2, G2)
    ref = np.array([lp_intersects(c1[i], G1[i], c2[i], G2[i]) for i in range(300)])
    # LP tolerances differ slightly; the engine may only be more conservative
    assert np.all(ours | ~ref)
    assert np.mean(ours == ref) > 0.98


def test_set_set_intersection_agrees_with_shapely(rng: np.random.Generator) -> None:
    c1, G1 = _random_sets(rng, 1000, 4, 1.5, 0.4)
    c2, G2 = _random_sets(rng, 1000, 3, 1.5, 0.4)
    ours = sets_intersect_sets(c1, G1, c2, G2)
    for i, (a, b) in enumerate(zip(_shapely_sets(c1, G1), _shapely_sets(c2, G2), strict=True)):
        if a.intersects(b):
            assert ours[i]
        elif ours[i]:
            assert a.distance(b) < 1e-7


def test_eta_int_only_compares_overlapping_time_intervals() -> None:
    G = np.tile(np.array([[0.2, 0.0], [0.0, 0.2]]), (1, 3, 1, 1))
    mine = _tube(np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]]), G)
    # the other robot sits where I will be at step 2, but only during step 0
    other = _tube(np.array([[[2.0, 0.0], [5.0, 5.0], [5.0, 5.0]]]), G)
    assert eta_int(mine, [("svea", other)]).ok[0]
    res = eta_int(mine, [("svea", other)], time_agnostic=True)
    assert not res.ok[0]
    assert res.robot_id[0] == "svea" and res.step[0] == 2
    # same place at the same time is a hit, naming the robot and step
    other2 = _tube(np.array([[[5.0, 5.0], [1.1, 0.0], [5.0, 5.0]]]), G)
    res2 = eta_int(mine, [("a", other), ("b", other2)])
    assert not res2.ok[0] and res2.robot_id[0] == "b" and res2.step[0] == 1


def test_compile_rejects_empty_and_degenerate_polygons() -> None:
    with pytest.raises(ReachInputError, match=r"polygons\[0\]"):
        compile_obstacles([Polygon()])
    with pytest.raises(ReachInputError, match=r"polygons\[1\]"):
        compile_obstacles([box(0, 0, 1, 1), np.array([[0.0, 0.0], [1.0, 1.0]])])
    with pytest.raises(ReachInputError, match="geom"):
        compile_corridor(Polygon())
    assert isinstance(compile_obstacles([]), CompiledObstacles)
