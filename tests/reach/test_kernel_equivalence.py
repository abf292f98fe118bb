"""The kernels' fast paths give bit-identical results to the formulas as first written
(tests/reach/_oracles.py) on random inputs: cutting numpy's per-call overhead must not
change a single set, so it cannot change a decision."""

from __future__ import annotations

import numpy as np
from _oracles import reference_unicycle_sets
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.reach._checks import as_float_array, check_finite, nonnegative
from shared.reach._errors import ReachInputError
from shared.reach.footprint import Disc, Rectangle
from shared.reach.stop import StopManoeuvre
from shared.reach.tube import Tube, TubeBatch, reach_tube_unchecked, reach_tubes_unchecked
from shared.reach.unicycle import unicycle_sets


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shapes and bits (signs of zeros included)."""
    return a.shape == b.shape and bool(np.array_equal(a, b)) and bool(
        np.array_equal(np.signbit(a), np.signbit(b)))


def _unicycle_args(seed: int) -> tuple[tuple, dict]:
    """Random kernel arguments in every shape the kernel accepts: held or per-step inputs,
    per-candidate or shared initial state, radius and disturbance."""
    rng = np.random.default_rng(seed)
    B, N = int(rng.integers(1, 7)), int(rng.integers(1, 14))
    held = rng.random() < 0.4

    def maybe_batched(n: int, scale: float, nonneg: bool) -> np.ndarray:
        x = rng.normal(size=(n,) if rng.random() < 0.5 else (B, n)) * scale
        return np.abs(x) if nonneg else x

    u = rng.normal(size=(B, 2) if held else (B, N, 2)) * rng.choice([0.0, 0.3, 2.0])
    if rng.random() < 0.2:
        u[..., 1] = 0.0  # straight arcs: sinc at 0
    du_shape = [(2,), (B, 2)] + ([] if held else [(B, N, 2)])
    du = np.abs(rng.normal(size=du_shape[int(rng.integers(len(du_shape)))])) * rng.choice([0.0, 0.05, 1.0])
    return ((maybe_batched(3, 5.0, False), u, du, maybe_batched(3, 0.3, True), maybe_batched(3, 0.1, True),
             float(rng.uniform(0.01, 0.5)), N), {"point_sets": bool(rng.random() < 0.5)})


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_unicycle_sets_match_the_reference(seed: int) -> None:
    args, kwargs = _unicycle_args(seed)
    new, ref = unicycle_sets(*args, **kwargs), reference_unicycle_sets(*args, **kwargs)
    for name in ("point_c", "point_G", "interval_c", "interval_G"):
        assert _same(getattr(new, name), getattr(ref, name)), name


def _tube_fields(t: Tube) -> dict[str, np.ndarray]:
    return {name: getattr(t, name) for name in ("t0", "t1", "centers", "generators", "pos_centers",
                                                "pos_generators", "inputs", "point_generators")}


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_fused_tube_batches_match_one_call_each(seed: int) -> None:
    """Batches of different schedule lengths propagated together (padded to the longest)
    give every tube exactly as its own call does, footprints and reduction included."""
    rng = np.random.default_rng(seed)
    footprints = [Disc(0.3), Disc(0.35), Rectangle(0.6, 0.4), None]
    batches = []
    for _ in range(int(rng.integers(1, 5))):
        B, N = int(rng.integers(1, 5)), int(rng.integers(1, 12))
        fps = [(1, footprints[int(rng.integers(len(footprints)))]) for _ in range(B)]
        batches.append(TubeBatch(
            x0=rng.normal(size=(B, 3)) * 3, u=rng.normal(size=(B, N, 2)), x_radius=np.abs(rng.normal(size=(B, 3))) * 0.1,
            du=np.abs(rng.normal(size=(B, N, 2))) * 0.1, W=np.abs(rng.normal(size=(B, 3))) * 0.05, footprint=fps,
            nominal=rng.normal(size=(B, 2)) if rng.random() < 0.5 else None))
    max_order = None if rng.random() < 0.5 else int(rng.integers(3, 12))
    pos_generators = int(rng.integers(2, 9))
    fused = reach_tubes_unchecked(batches, 0.1, max_order, pos_generators, 2.5)
    for b, tube in zip(batches, fused, strict=True):
        alone = reach_tube_unchecked(b.x0, b.u, b.x_radius, b.du, b.W, 0.1, int(b.u.shape[1]), b.footprint,
                                     max_order, pos_generators, 2.5, b.nominal)
        for name, value in _tube_fields(alone).items():
            assert _same(_tube_fields(tube)[name], value), name


_plain = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10), st.booleans(),
                   st.just("x"), st.none())


@settings(max_examples=400, deadline=None)
@given(st.one_of(_plain, st.lists(_plain, max_size=4).map(tuple), st.lists(_plain, max_size=4),
                 st.lists(st.lists(_plain, min_size=1, max_size=3).map(tuple), min_size=1, max_size=3).map(tuple)),
       st.sampled_from([None, (3,), (2,), (None, 2)]), st.sampled_from([0, 1, 2]), st.booleans())
def test_plain_number_checks_accept_what_the_numpy_checks_accept(value, shape, min_ndim, nonneg) -> None:
    """`check_finite` (Python numbers checked without numpy) accepts and refuses exactly
    what `as_float_array` (+ `nonnegative`) does, with the same error."""
    def numpy_path() -> None:
        arr = as_float_array(value, "arg", shape=shape, min_ndim=min_ndim)
        if nonneg:
            nonnegative(arr, "arg")

    def outcome(f) -> object:
        try:
            f()
        except ReachInputError as exc:
            return str(exc)
        return None

    assert outcome(lambda: check_finite(value, "arg", shape=shape, min_ndim=min_ndim, nonneg=nonneg)) == \
        outcome(numpy_path)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_stop_durations_match_duration_row_by_row(seed: int, car_like: bool) -> None:
    rng = np.random.default_rng(seed)
    stop = StopManoeuvre(decel=float(rng.uniform(0.1, 3)), omega_decel=float(rng.uniform(0.1, 3)),
                         lag=float(rng.uniform(0, 0.5)))
    bounds = rng.normal(size=(int(rng.integers(1, 12)), 2)) * rng.choice([0.01, 1.0, 10.0])
    rows = [stop.duration(float(v), float(w), car_like=car_like) for v, w in bounds]
    assert stop.durations(bounds, car_like=car_like).tolist() == rows
