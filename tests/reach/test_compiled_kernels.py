"""The compiled kernels (shared/reach/_kernels.py) give exactly what the numpy versions
they replaced give (tests/reach/_oracles.py), on random inputs and their edge cases:
zero generators, degenerate (segment- and point-like) sets, sets touching obstacles
exactly (integer coordinates), empty batches. A divergence of a kernel fails here."""

from __future__ import annotations

import numpy as np
import pytest
from _oracles import (
    reference_eta_cor,
    reference_eta_int,
    reference_eta_obs,
    reference_input_schedule,
    reference_nominal_endpoints,
    reference_pairs_intersect,
    reference_reduce_girard,
    reference_set_data,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Polygon, box

from shared.reach import ReachInputError, reach_tube
from shared.reach import _kernels as K
from shared.reach.candidates import nominal_endpoints
from shared.reach.predicates import (
    _DIRS,
    PredicateResult,
    StepwiseObstacles,
    _set_data,
    compile_corridor,
    compile_obstacles,
    eta_cor,
    eta_int,
    eta_obs,
    sets_intersect_sets,
)
from shared.reach.stop import StopManoeuvre, input_schedule
from shared.reach.tube import Tube
from shared.reach.zonotope import reduce_girard_batched

seeds = st.integers(0, 2**32 - 1)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shapes and bits (NaN where NaN, signs of zeros included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f")) and bool(
        np.array_equal(np.signbit(a), np.signbit(b)) if a.dtype.kind == "f" else True)


def _same_result(new: PredicateResult, ref: PredicateResult) -> None:
    for name in ("ok", "violated", "step", "index", "t0", "t1"):
        assert _same(getattr(new, name), getattr(ref, name)), name
    assert new.robot_id == ref.robot_id


def _generators(rng: np.random.Generator, shape: tuple[int, ...], m: int) -> np.ndarray:
    """Random generators (..., 2, m) with the edge cases mixed in: zero columns, all
    columns parallel (a segment), all zero (a point), integer-valued (exact ties)."""
    G = rng.normal(size=shape + (2, m)) * rng.choice([0.05, 0.5, 2.0])
    kind = rng.random()
    if kind < 0.15:
        G = G[..., :1, :] * np.array([[1.0], [0.5]])  # parallel columns: a segment
    elif kind < 0.25:
        G = np.zeros_like(G)
    elif kind < 0.45:
        G = np.round(G * 2) / 2
    if m and rng.random() < 0.5:
        G[..., rng.integers(0, m)] = 0.0  # a zero generator
    return np.ascontiguousarray(G)


def _tube(rng: np.random.Generator, B: int, N: int, m: int, spread: float = 3.0) -> Tube:
    c = rng.normal(size=(B, N, 2)) * spread
    if rng.random() < 0.3:
        c = np.round(c)
    dt = float(rng.choice([0.1, 0.25]))
    t0 = float(rng.choice([0.0, 0.05, 0.3])) + np.arange(N) * dt
    t1 = t0 + dt
    if N and rng.random() < 0.3:
        t1[-1] = np.inf  # held at standstill
    return Tube(t0=t0, t1=t1, centers=np.zeros((B, N, 3)), generators=np.zeros((B, N, 3, 1)), pos_centers=c,
                pos_generators=_generators(rng, (B, N), m), inputs=np.zeros((B, 2)))


def _polygons(rng: np.random.Generator, k: int) -> list[Polygon | MultiPolygon]:
    out: list[Polygon | MultiPolygon] = []
    for _ in range(k):
        x, y = rng.normal(size=2) * 3
        w, h = rng.uniform(0.2, 2.0, size=2)
        if rng.random() < 0.3:
            x, y, w, h = np.round([x, y, w, h]) + np.array([0, 0, 1, 1])
        shape = rng.random()
        if shape < 0.4:
            out.append(box(x, y, x + w, y + h))
        elif shape < 0.7:
            pts = rng.normal(size=(7, 2)) * [w, h] + [x, y]
            out.append(Polygon(pts).convex_hull)
        elif shape < 0.9:
            out.append(Polygon(box(x, y, x + 2 * w, y + 2 * h).exterior.coords,
                               [box(x + 0.5 * w, y + 0.5 * h, x + 1.5 * w, y + 1.5 * h).exterior.coords]))
        else:
            out.append(MultiPolygon([box(x, y, x + w, y + h), box(x + 2 * w, y, x + 3 * w, y + h)]))
    return [p for p in out if p.is_valid and p.area > 0]


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_pairwise_sum_is_numpys_sum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.choice([rng.integers(0, 20), rng.integers(0, 140), rng.integers(120, 800)]))
    a = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, size=n)
    assert _same(K.pairwise_sum(a, n), np.sum(a))


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_set_data_matches_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P, m = int(rng.integers(0, 30)), int(rng.choice([rng.integers(0, 17), 140]))
    c = rng.normal(size=(P, 2))
    G = _generators(rng, (P,), m)
    new, ref = _set_data(c, G), reference_set_data(c, G)
    for name in ("N", "h", "r", "s", "rin"):
        assert _same(getattr(new, name), ref[name]), name


@settings(max_examples=150, deadline=None)
@given(seeds)
def test_eta_obs_matches_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    B, N = int(rng.integers(1, 5)), int(rng.integers(1, 9))
    tube = _tube(rng, B, N, int(rng.integers(0, 12)))
    polygons = _polygons(rng, int(rng.integers(0, 6)))
    obstacles = compile_obstacles(polygons)
    _same_result(eta_obs(tube, obstacles), reference_eta_obs(tube, obstacles))
    if obstacles.count:
        # bands of the same obstacles grown over the horizon, possibly past the tube's end
        cuts = sorted({0, *rng.integers(1, N + 3, size=2).tolist()})
        bands = tuple((a, b, compile_obstacles([p.buffer(0.2 * i, join_style="mitre") for p in polygons]))
                      for i, (a, b) in enumerate(zip(cuts, cuts[1:] + [N + 3], strict=True)))
        stepwise = StepwiseObstacles(bands)
        _same_result(eta_obs(tube, stepwise), reference_eta_obs(tube, stepwise))


@settings(max_examples=150, deadline=None)
@given(seeds)
def test_eta_cor_matches_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    B, N = int(rng.integers(1, 5)), int(rng.integers(1, 9))
    tube = _tube(rng, B, N, int(rng.integers(0, 12)), spread=float(rng.choice([1.0, 4.0])))
    holes = [p for p in _polygons(rng, int(rng.integers(0, 3))) if isinstance(p, Polygon) and not p.interiors]
    outer = box(-6, -6, 6, 6) if rng.random() < 0.7 else MultiPolygon([box(-6, -6, 0, 6), box(0.5, -6, 6, 6)])
    corridor_geom = outer.difference(MultiPolygon(holes).buffer(0)) if holes else outer
    if corridor_geom.is_empty or not corridor_geom.is_valid:
        return
    corridor = compile_corridor(corridor_geom)
    _same_result(eta_cor(tube, corridor), reference_eta_cor(tube, corridor))


@settings(max_examples=150, deadline=None)
@given(seeds, st.booleans())
def test_eta_int_matches_the_reference(seed: int, time_agnostic: bool) -> None:
    rng = np.random.default_rng(seed)
    B, N = int(rng.integers(1, 5)), int(rng.integers(1, 9))
    tube = _tube(rng, B, N, int(rng.integers(0, 12)), spread=1.5)
    others = [(f"r{j}", _tube(rng, int(rng.integers(1, 3)), int(rng.integers(1, 12)), int(rng.integers(0, 12)),
                              spread=1.5))
              for j in range(int(rng.integers(0, 5)))]
    _same_result(eta_int(tube, others, time_agnostic=time_agnostic),
                 reference_eta_int(tube, others, time_agnostic=time_agnostic))


@settings(max_examples=150, deadline=None)
@given(seeds)
def test_set_pairs_match_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    Q = int(rng.integers(0, 40))
    c1, c2 = rng.normal(size=(Q, 2)), rng.normal(size=(Q, 2))
    G1, G2 = _generators(rng, (Q,), int(rng.integers(1, 12))), _generators(rng, (Q,), int(rng.integers(1, 12)))
    ar = np.arange(Q)
    ref = reference_pairs_intersect(reference_set_data(c1, G1), reference_set_data(c2, G2), ar, ar)
    assert _same(sets_intersect_sets(c1, G1, c2, G2), ref)


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_girard_reduction_matches_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m = int(rng.choice([2, 3])), int(rng.integers(1, 45))
    shape = tuple(int(s) for s in rng.integers(1, 4, size=int(rng.integers(0, 3))))
    G = rng.normal(size=shape + (n, m)) * rng.choice([0.0, 1e-9, 1.0, 1e6], size=shape + (n, m))
    if rng.random() < 0.4:
        G = np.round(G)  # equal scores: ties broken as numpy's argpartition breaks them
    k = int(rng.integers(n, m + 3))
    c = np.zeros(shape + (n,))
    assert _same(reduce_girard_batched(c, G, k)[1], reference_reduce_girard(c, G, k)[1])


def test_robot_slices_take_their_rows_of_the_batch_set_data() -> None:
    """A candidate slice's predicates (set data cut from the batch's) equal those of the
    same tube built on its own."""
    rng = np.random.default_rng(3)
    batch = _tube(rng, 6, 7, 8)
    obstacles = compile_obstacles(_polygons(rng, 5))
    others = [("a", _tube(rng, 1, 9, 6, spread=1.5))]
    eta_obs(batch, obstacles)  # the batch's set data first
    for sl in (slice(0, 2), slice(2, 5), slice(5, 6)):
        cut = batch.candidates(sl)
        alone = Tube(t0=cut.t0, t1=cut.t1, centers=cut.centers, generators=cut.generators,
                     pos_centers=cut.pos_centers.copy(), pos_generators=cut.pos_generators.copy(), inputs=cut.inputs)
        _same_result(eta_obs(cut, obstacles), eta_obs(alone, obstacles))
        _same_result(eta_int(cut.held_at_end(), others), eta_int(alone.held_at_end(), others))


def test_the_kernels_are_given_nothing_but_finite_sets() -> None:
    """NaN or infinite inputs are refused where they enter, and numbers that overflow on
    the way (a huge initial set) are refused by the tube's finiteness check: the
    compiled loops keep NaN and inf visible (np.minimum/np.maximum semantics)."""
    kwargs = dict(x_radius=[0.01, 0.01, 0.01], du=[0.01, 0.01], dt=0.1, steps=5)
    for x0 in ([np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]):
        with pytest.raises(ReachInputError):
            reach_tube(x0, [0.5, 0.1], **kwargs)
    with pytest.raises(ReachInputError, match="finite"):
        reach_tube([0.0, 0.0, 0.0], [0.5, 0.1], **(kwargs | {"x_radius": [0.01, 0.01, 1e155]}))
    assert K._minimum(np.nan, 1.0) != K._minimum(np.nan, 1.0)
    assert K._maximum(1.0, np.nan) != K._maximum(1.0, np.nan)
    # inscribed-disc radius of a degenerate set is 0 (no definite hits from a segment)
    assert K.set_data(np.zeros((1, 2, 3)), _DIRS)[4][0] == 0.0


def test_segment_like_sets_on_the_line_of_a_boundary_or_another_set_are_not_hits() -> None:
    """Degenerate sets: the facet normals of a segment cannot separate it from a collinear
    segment, the axis tests (bounding boxes, fixed directions) do. A segment on the line
    of a corridor edge, beside it, stays inside; two collinear disjoint segments miss."""
    corridor = compile_corridor(box(0, 0, 10, 10).difference(box(0, 5, 3, 10)))  # an edge y = 5, x in [0, 3]
    c = np.array([[[6.5, 5.0]]])
    tube = Tube(t0=np.zeros(1), t1=np.ones(1), centers=np.zeros((1, 1, 3)), generators=np.zeros((1, 1, 3, 1)),
                pos_centers=c, pos_generators=np.array([[[[0.5], [0.0]]]]), inputs=np.zeros((1, 2)))
    assert eta_cor(tube, corridor).ok[0] and reference_eta_cor(tube, corridor).ok[0]
    G = np.array([[[0.5], [0.0]]])
    assert not sets_intersect_sets(np.array([[0.0, 0.0]]), G, np.array([[2.0, 0.0]]), G)[0]
    assert sets_intersect_sets(np.array([[0.0, 0.0]]), G, np.array([[1.0, 0.0]]), G)[0]  # end to end: touching


@settings(max_examples=200, deadline=None)
@given(seeds, st.booleans())
def test_input_schedules_match_the_reference(seed: int, car_like: bool) -> None:
    rng = np.random.default_rng(seed)
    B, n_total = int(rng.integers(1, 6)), int(rng.integers(1, 40))
    n_exec = int(rng.integers(0, n_total + 3))
    lo, hi = rng.normal(size=(B, 2)), rng.normal(size=(B, 2))
    if rng.random() < 0.3:
        lo[rng.random((B, 2)) < 0.5] = 0.0  # on the hull's edge (signed zeros too)
        hi[rng.random((B, 2)) < 0.5] = -0.0
    stop = StopManoeuvre(decel=float(rng.uniform(0.1, 3)), omega_decel=float(rng.uniform(0.1, 3)),
                         lag=float(rng.choice([0.0, rng.uniform(0, 0.5)])))
    slack = (float(abs(rng.normal()) * 0.1), float(abs(rng.normal()) * 0.1))
    kappa = float(rng.uniform(0.5, 3)) if car_like else None
    args = (lo, hi, slack, n_exec, n_total, 1 / 30, stop)
    new, ref = input_schedule(*args, max_curvature=kappa), reference_input_schedule(*args, max_curvature=kappa)
    assert _same(new[0], ref[0]) and _same(new[1], ref[1])


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_nominal_endpoints_match_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(int(rng.integers(0, 12)), 2))
    u[rng.random(u.shape[0]) < 0.3, 1] = 0.0  # straight arcs: sinc at 0
    q = rng.normal(size=3) * 4
    T = float(rng.uniform(0.1, 3))
    assert _same(nominal_endpoints(q, u, T), reference_nominal_endpoints(q, u, T))
