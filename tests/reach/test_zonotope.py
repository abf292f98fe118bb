"""Zonotope operations: enlarging operations keep points, exact containment agrees with LP."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.optimize import linprog
from shapely.geometry import MultiPoint, Polygon

from shared.reach import (
    ReachInputError,
    Zonotope,
    add_box,
    contains_points,
    enclose,
    interval_hull,
    linear_map,
    minkowski_sum,
    polygon_vertices,
    project,
    reduce_girard,
    support,
)

finite = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)


def _zono(n: int, m: int) -> st.SearchStrategy[Zonotope]:
    return st.builds(
        lambda c, G: Zonotope(c, G),
        arrays(np.float64, (n,), elements=finite),
        arrays(np.float64, (n, m), elements=finite),
    )


def _sample(z: Zonotope, rng: np.random.Generator, k: int) -> np.ndarray:
    beta = rng.uniform(-1, 1, size=(k, z.n_generators))
    beta[: k // 2] = np.sign(beta[: k // 2])  # vertices too
    return z.c + beta @ z.G.T


def _lp_contains(c: np.ndarray, G: np.ndarray, p: np.ndarray) -> bool:
    m = G.shape[1]
    res = linprog(np.zeros(m), A_eq=G, b_eq=p - c, bounds=[(-1, 1)] * m, method="highs")
    return bool(res.status == 0)


@settings(max_examples=60, deadline=None)
@given(z=_zono(3, 12), order=st.integers(3, 11), seed=st.integers(0, 2**31))
def test_girard_reduction_only_enlarges_3d(z: Zonotope, order: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    r = reduce_girard(z, order)
    assert r.n_generators <= order
    pts = _sample(z, rng, 200)
    assert contains_points(r, pts, tol=1e-9).all()
    d = rng.normal(size=(32, 3))
    assert np.all(support(r, d) >= support(z, d) - 1e-9)


@settings(max_examples=60, deadline=None)
@given(z=_zono(2, 15), order=st.integers(2, 14), seed=st.integers(0, 2**31))
def test_girard_reduction_only_enlarges_2d(z: Zonotope, order: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    r = reduce_girard(z, order)
    assert r.n_generators <= order
    assert contains_points(r, _sample(z, rng, 300), tol=1e-9).all()
    d = rng.normal(size=(32, 2))
    assert np.all(support(r, d) >= support(z, d) - 1e-9)


def test_girard_reduction_keeps_interval_hull(rng: np.random.Generator) -> None:
    z = Zonotope(rng.normal(size=(5, 3)), rng.normal(size=(5, 3, 30)))
    r = reduce_girard(z, 8)
    lo, hi = interval_hull(z)
    lo_r, hi_r = interval_hull(r)
    assert np.all(lo_r <= lo + 1e-12) and np.all(hi_r >= hi - 1e-12)


@settings(max_examples=60, deadline=None)
@given(z1=_zono(2, 5), z2=_zono(2, 5), seed=st.integers(0, 2**31))
def test_enclose_contains_both_sets_and_their_convex_hull(
    z1: Zonotope, z2: Zonotope, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    e = enclose(z1, z2)
    beta = rng.uniform(-1, 1, size=(200, 5))
    lam = rng.uniform(0, 1, size=(200, 1))
    lam[:50] = 0.0
    lam[50:100] = 1.0
    pts = (1 - lam) * (z1.c + beta @ z1.G.T) + lam * (z2.c + beta @ z2.G.T)
    assert contains_points(e, pts, tol=1e-9).all()
    assert contains_points(e, _sample(z1, rng, 100), tol=1e-9).all()
    assert contains_points(e, _sample(z2, rng, 100), tol=1e-9).all()


def test_contains_points_agrees_with_lp_in_3d(rng: np.random.Generator) -> None:
    for _ in range(20):
        z = Zonotope(rng.normal(size=3), rng.normal(size=(3, 6)))
        pts = z.c + rng.normal(size=(40, 3)) * 1.5
        ours = contains_points(z, pts, tol=0.0)
        ref = np.array([_lp_contains(z.c, z.G, p) for p in pts])
        assert np.array_equal(ours, ref)


def test_contains_points_agrees_with_shapely_in_2d(rng: np.random.Generator) -> None:
    for _ in range(50):
        z = Zonotope(rng.normal(size=2), rng.normal(size=(2, 5)))
        poly = Polygon(polygon_vertices(z))
        pts = z.c + rng.normal(size=(200, 2)) * 2.0
        ours = contains_points(z, pts, tol=0.0)
        ref = np.array([poly.buffer(1e-9).contains(MultiPoint([tuple(p)]).geoms[0]) for p in pts])
        far = np.array(
            [poly.exterior.distance(MultiPoint([tuple(p)]).geoms[0]) > 1e-7 for p in pts]
        )
        assert np.array_equal(ours[far], ref[far])


def test_degenerate_segment_zonotope_containment_is_exact() -> None:
    z = Zonotope(
        np.zeros(2), np.array([[1.0, 0.5], [1.0, 0.5]])
    )  # segment from -(1.5,1.5) to (1.5,1.5)
    pts = np.array([[1.4, 1.4], [1.6, 1.6], [0.0, 0.1], [-1.5, -1.5]])
    assert contains_points(z, pts, tol=1e-12).tolist() == [True, False, False, True]


def test_polygon_vertices_are_the_convex_hull_of_the_vertex_set(rng: np.random.Generator) -> None:
    for _ in range(30):
        G = rng.normal(size=(2, 4))
        z = Zonotope(rng.normal(size=2), G)
        corners = np.array(np.meshgrid(*[[-1, 1]] * 4)).reshape(4, -1).T
        hull = MultiPoint([tuple(p) for p in z.c + corners @ G.T]).convex_hull
        poly = Polygon(polygon_vertices(z))
        assert poly.is_valid
        assert abs(poly.area - hull.area) < 1e-9
        assert poly.symmetric_difference(hull).area < 1e-9


def test_polygon_vertices_are_batched() -> None:
    z = Zonotope(np.zeros((3, 4, 2)), np.ones((3, 4, 2, 5)))
    assert polygon_vertices(z).shape == (3, 4, 10, 2)


def test_linear_map_minkowski_and_box_are_exact_on_samples(rng: np.random.Generator) -> None:
    z = Zonotope(rng.normal(size=3), rng.normal(size=(3, 4)))
    A = rng.normal(size=(2, 3))
    mz = linear_map(z, A)
    pts = _sample(z, rng, 100)
    assert contains_points(mz, pts @ A.T, tol=1e-9).all()
    s = minkowski_sum(z, add_box(Zonotope(np.zeros(3), np.zeros((3, 0))), [0.1, 0.2, 0.3]))
    assert s.n_generators == 7
    assert np.allclose(support(s, np.eye(3)), support(z, np.eye(3)) + [0.1, 0.2, 0.3])
    assert project(z, (0, 2)).c.tolist() == [z.c[0], z.c[2]]


def test_support_function_matches_vertices(rng: np.random.Generator) -> None:
    z = Zonotope(rng.normal(size=2), rng.normal(size=(2, 5)))
    v = polygon_vertices(z)
    d = rng.normal(size=(20, 2))
    assert np.allclose(support(z, d), (v @ d.T).max(axis=0))


def test_zonotope_rejects_nan_and_mismatched_shapes() -> None:
    with pytest.raises(ReachInputError, match="c"):
        Zonotope(np.array([np.nan, 0.0]), np.zeros((2, 1)))
    with pytest.raises(ReachInputError, match="G"):
        Zonotope(np.zeros(2), np.zeros((3, 1)))
    with pytest.raises(ReachInputError, match="max_generators"):
        reduce_girard(Zonotope(np.zeros(3), np.eye(3)), 2)
    with pytest.raises(ReachInputError, match="z2"):
        enclose(Zonotope(np.zeros(2), np.eye(2)), Zonotope(np.zeros(2), np.ones((2, 3))))
    with pytest.raises(ReachInputError, match="radius"):
        Zonotope.from_box([0, 0], [-1, 1])
