"""Reachable tubes: per-step time-interval sets of B candidate inputs.

Frame: world frame; units: metres, radians, seconds (absolute times, from
``t_start``).  Shapes (CORA convention, generators as columns):

* ``t0``, ``t1``: (N,) start/end of step k's time interval [t0_k, t1_k];
* ``centers`` (B, N, 3), ``generators`` (B, N, 3, m): 3-D time-interval sets
  that contain q(t) for every t ∈ [t0_k, t1_k] (see :mod:`.unicycle`), reduced
  to ``max_order`` generators with Girard (2005) reduction (or unreduced);
* ``pos_centers`` (B, N, 2), ``pos_generators`` (B, N, 2, m2): their 2-D
  position projection, reduced to ``pos_generators`` columns, Minkowski-summed
  with the robot footprint (:mod:`.footprint`).  These are the sets the
  predicates test.

A tube never claims less than the true system can reach: it is built only by
operations that enlarge (projection, Girard reduction, Minkowski sums).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array, nonnegative, positive_float, positive_int
from ._errors import ReachInputError
from .footprint import Disc, Footprint, Rectangle, footprint_generators, heading_free_generators
from .unicycle import unicycle_sets
from .zonotope import reduce_girard_batched

Derived = TypeVar("Derived")

__all__ = ["DEFAULT_DISTURBANCE", "Tube", "TubeBatch", "reach_tube", "reach_tubes_unchecked"]

FloatArray = NDArray[np.float64]

DEFAULT_DISTURBANCE: tuple[float, float, float] = (0.06, 0.05, 0.08)
"""Disturbance rate bounds W (m/s, m/s, rad/s), the paper's W read as rates."""


@dataclass(frozen=True, eq=False)
class Tube:
    """Time-interval reachable sets of B candidates over N steps (see module docstring)."""

    t0: FloatArray
    t1: FloatArray
    centers: FloatArray
    generators: FloatArray
    pos_centers: FloatArray
    pos_generators: FloatArray
    inputs: FloatArray
    #: (B, N, 2, m2) position sets of the robot's reference point, before the footprint
    #: is added (None for tubes built without them).
    point_generators: FloatArray | None = None
    #: Steps of the execution phase (the command may be executed until t1[exec_steps−1]);
    #: the steps after it are the stop manoeuvre to standstill. None: no stop phase.
    exec_steps: int | None = None

    def centre_view(self) -> Tube:
        """The same tube with the footprint left out (reference-point sets).

        For constraints already expressed in centre-point space (obstacles inflated by
        the robot radius, corridor eroded by it: paper eq. 4), so the footprint is not
        counted twice.
        """
        if self.point_generators is None:
            raise ReachInputError("tube", "a tube built with point sets", "no point_generators")
        view = Tube(t0=self.t0, t1=self.t1, centers=self.centers, generators=self.generators,
                    pos_centers=self.pos_centers, pos_generators=self.point_generators,
                    inputs=self.inputs, point_generators=self.point_generators, exec_steps=self.exec_steps)
        if self._source is not None:
            # cut from the batch's own centre view, so both share what is derived from them
            batch, sl = self._source
            object.__setattr__(view, "_source", (batch._batch_centre_view(), sl))
        return view

    def _batch_centre_view(self) -> Tube:
        """:meth:`centre_view`, made once per tube (for the tubes cut from this one)."""
        if self._centre is None:
            object.__setattr__(self, "_centre", self.centre_view())
        assert self._centre is not None
        return self._centre

    _cache: dict[str, object] = field(default_factory=dict, init=False, repr=False, compare=False)
    #: The batch tube this one's candidates were cut from, and which (candidate slice):
    #: what is derived per set is derived once per batch (:meth:`memo_rows`).
    _source: tuple[Tube, slice] | None = field(default=None, init=False, repr=False, compare=False)
    #: This tube's centre view, once made (not shared with tubes of other times).
    _centre: Tube | None = field(default=None, init=False, repr=False, compare=False)

    def memo(self, key: str, build: Callable[[], Derived]) -> Derived:
        """What `build` derives from this tube's sets, computed once per tube (the
        predicates' bounding box and set data: a team's committed tubes are met by every
        robot of the cycle). The tube is immutable, so the value never goes stale."""
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]  # type: ignore[return-value]

    def memo_rows(self, key: str, build: Callable[[Tube], Derived],
                  rows: Callable[[Derived, slice], Derived]) -> Derived:
        """:meth:`memo` of `build(tube)` for what is derived candidate by candidate: a tube
        cut from a batch (:meth:`candidates`) takes `rows(value of the batch, its slice)`,
        so a cycle's candidate and committed tube batches are each derived once, not once
        per robot."""
        def derive() -> Derived:
            if self._source is None:
                return build(self)
            batch, sl = self._source
            return rows(batch.memo_rows(key, build, rows), sl)

        return self.memo(key, derive)

    @property
    def n_candidates(self) -> int:
        """B."""
        return int(self.centers.shape[0])

    @property
    def n_steps(self) -> int:
        """N."""
        return int(self.t0.shape[0])

    def candidate(self, index: int) -> Tube:
        """The tube of one candidate (B = 1)."""
        if not 0 <= index < self.n_candidates:
            raise ReachInputError("index", f"an integer in [0, {self.n_candidates})", index)
        return self.candidates(slice(index, index + 1))

    def candidates(self, sl: slice) -> Tube:
        """The tubes of candidates `sl` (all steps)."""
        start, stop, step = sl.indices(self.n_candidates)
        cut = Tube(
            t0=self.t0,
            t1=self.t1,
            centers=self.centers[sl],
            generators=self.generators[sl],
            pos_centers=self.pos_centers[sl],
            pos_generators=self.pos_generators[sl],
            inputs=self.inputs[sl],
            point_generators=None if self.point_generators is None else self.point_generators[sl],
            exec_steps=self.exec_steps,
        )
        if step == 1:
            object.__setattr__(cut, "_source", (self, slice(start, max(start, stop))))
        return cut

    def steps(self, sl: slice) -> Tube:
        """Steps `sl` of every candidate (absolute times kept)."""
        return Tube(
            t0=self.t0[sl],
            t1=self.t1[sl],
            centers=self.centers[:, sl],
            generators=self.generators[:, sl],
            pos_centers=self.pos_centers[:, sl],
            pos_generators=self.pos_generators[:, sl],
            inputs=self.inputs,
            point_generators=None if self.point_generators is None else self.point_generators[:, sl],
        )

    def held_at_end(self) -> Tube:
        """The same tube whose last set holds for every later time (its last step ends at
        +∞): a tube that ends at standstill, for the time-aware inter-robot test."""
        t1 = self.t1.copy()
        t1[-1] = np.inf
        return self._same_sets(Tube(t0=self.t0, t1=t1, centers=self.centers, generators=self.generators,
                                    pos_centers=self.pos_centers, pos_generators=self.pos_generators,
                                    inputs=self.inputs, point_generators=self.point_generators,
                                    exec_steps=self.exec_steps))

    def _same_sets(self, other: Tube) -> Tube:
        """`other` has this tube's sets (only times or labels differ): it shares what the
        predicates cached about them."""
        other._cache.update(self._cache)
        object.__setattr__(other, "_source", self._source)
        return other

    def with_exec_steps(self, n: int) -> Tube:
        """The same tube, its first `n` steps marked as the execution phase."""
        return self._same_sets(Tube(t0=self.t0, t1=self.t1, centers=self.centers, generators=self.generators,
                                    pos_centers=self.pos_centers, pos_generators=self.pos_generators,
                                    inputs=self.inputs, point_generators=self.point_generators,
                                    exec_steps=int(n)))

    def to_dict(self, index: int = 0) -> dict[str, Any]:
        """JSON-friendly dict of one candidate's 2-D position (+footprint) sets, in time order."""
        one = self.candidate(index)
        # (tolist gives the same Python floats as float() of each element, in one call)
        t0, t1 = self.t0.tolist(), self.t1.tolist()
        centers = one.pos_centers[0].tolist()
        generators = one.pos_generators[0].transpose(0, 2, 1).tolist()
        return {
            "input": one.inputs[0].tolist(),
            "steps": [
                {"t0": t0[k], "t1": t1[k], "center": centers[k], "generators": generators[k]}
                for k in range(self.n_steps)
            ],
        }


def _vec(value: ArrayLike, argument: str, n: int, batch: int | None = None) -> FloatArray:
    arr = as_float_array(value, argument, shape=(n,), min_ndim=1)
    if arr.ndim > 2 or (arr.ndim == 2 and batch is not None and arr.shape[0] not in (1, batch)):
        raise ReachInputError(argument, f"shape ({n},) or (B, {n})", f"shape {arr.shape}")
    if arr.ndim == 2 and batch is None:
        raise ReachInputError(argument, f"shape ({n},)", f"shape {arr.shape}")
    return arr


def reach_tube(
    x0: ArrayLike,
    u: ArrayLike,
    *,
    x_radius: ArrayLike,
    du: ArrayLike,
    disturbance: ArrayLike | Sequence[float] = DEFAULT_DISTURBANCE,
    dt: float,
    steps: int,
    footprint: Footprint | None = None,
    max_order: int | None = 20,
    pos_generators: int = 6,
    t_start: float = 0.0,
) -> Tube:
    """Reachable tube of the uncertain unicycle for B candidate inputs.

    Args:
        x0: (3,) initial state (p_x, p_y, θ), world frame.
        u: (2,) or (B, 2) nominal inputs (v̄ [m/s], ω̄ [rad/s]) held over the horizon.
        x_radius: (3,) half-widths of the initial box (localisation uncertainty), >= 0.
        du: (2,) or (B, 2) half-widths (δv, δω) >= 0 of the time-varying input intervals.
        disturbance: (3,) disturbance rate bounds W >= 0.
        dt: step length Δt > 0 [s].
        steps: N >= 1.
        footprint: :class:`Disc` or :class:`Rectangle`; ``None`` means a point robot.
        max_order: generator count (>= 3) of the stored 3-D sets (Girard reduction);
            None stores them unreduced (2N + 5 generators).  Propagation itself
            is closed-form and never needs reduction (see :mod:`.unicycle`).
        pos_generators: generator count (>= 2) of the 2-D position sets before the footprint is added.
        t_start: absolute time of the initial state [s].

    Returns:
        :class:`Tube` with B candidates and N time-interval sets each.  Soundness
        argument: :mod:`.unicycle` (Althoff 2008 conservative linearisation with
        Lagrange remainder, CORA ``enclose`` for time intervals), Girard 2005.
    """
    x0_a = as_float_array(x0, "x0", shape=(3,), min_ndim=1)
    if x0_a.ndim != 1:
        raise ReachInputError("x0", "shape (3,)", f"shape {x0_a.shape}")
    u_a = as_float_array(u, "u", shape=(2,), min_ndim=1)
    if u_a.ndim == 1:
        u_a = u_a[None, :]
    if u_a.ndim != 2 or u_a.shape[0] < 1:
        raise ReachInputError("u", "shape (2,) or (B, 2) with B >= 1", f"shape {u_a.shape}")
    B = u_a.shape[0]
    xr = nonnegative(_vec(x_radius, "x_radius", 3), "x_radius")
    du_a = nonnegative(_vec(du, "du", 2, B), "du")
    W = nonnegative(_vec(disturbance, "disturbance", 3), "disturbance")
    dt_f = positive_float(dt, "dt")
    n = positive_int(steps, "steps")
    order = None if max_order is None else positive_int(max_order, "max_order")
    if order is not None and order < 3:
        raise ReachInputError("max_order", "an integer >= 3 or None", order)
    pg = positive_int(pos_generators, "pos_generators")
    if pg < 2:
        raise ReachInputError("pos_generators", "an integer >= 2", pg)
    if footprint is not None and not isinstance(footprint, (Disc, Rectangle)):
        raise ReachInputError("footprint", "a Disc, a Rectangle or None", type(footprint).__name__)
    try:
        ts = float(t_start)
    except (TypeError, ValueError) as exc:
        raise ReachInputError("t_start", "a finite number of seconds", repr(t_start)) from exc
    if not np.isfinite(ts):
        raise ReachInputError("t_start", "a finite number of seconds", repr(t_start))
    return reach_tube_unchecked(x0_a, u_a, xr, du_a, W, dt_f, n, footprint, order, pg, ts)


def reach_tube_unchecked(
    x0: FloatArray,
    u: FloatArray,
    x_radius: FloatArray,
    du: FloatArray,
    W: FloatArray,
    dt: float,
    steps: int,
    footprint: Footprint | None | Sequence[tuple[int, Footprint | None]],
    max_order: int | None,
    pos_generators: int,
    t_start: float,
    nominal: FloatArray | None = None,
) -> Tube:
    """Kernel of :func:`reach_tube` (inputs already validated; u is (B, 2), or (B, N, 2)
    with du (B, N, 2) for one input interval per step, see :mod:`.stop`).

    ``nominal`` (B, 2) is what the tube records as each candidate's input (default: u).

    x0, x_radius, du, W may be per candidate ((B, k) arrays).  ``footprint`` is
    one footprint for all candidates or a sequence of (count, footprint)
    groups covering the B candidates in order (several robots in one batch);
    footprint generator blocks of different widths are zero-padded.
    ``max_order=None`` stores the unreduced 3-D interval sets.
    """
    if u.ndim == 3:
        steps = int(u.shape[1])
    sets = unicycle_sets(x0, u, du, x_radius, W, dt, steps, point_sets=False)
    return _tube_of_sets(sets.interval_c, sets.interval_G, u, x_radius, dt, steps, footprint, max_order,
                         pos_generators, t_start, nominal)


@dataclass(frozen=True)
class TubeBatch:
    """The arguments of one :func:`reach_tube_unchecked` call (see there), per-step
    schedules: u and du (B, N, 2); x0, x_radius, W (B, 3)."""

    x0: FloatArray
    u: FloatArray
    x_radius: FloatArray
    du: FloatArray
    W: FloatArray
    footprint: Footprint | None | Sequence[tuple[int, Footprint | None]]
    nominal: FloatArray | None = None


def reach_tubes_unchecked(batches: Sequence[TubeBatch], dt: float, max_order: int | None, pos_generators: int,
                          t_start: float) -> list[Tube]:
    """:func:`reach_tube_unchecked` of each batch, whose schedules may differ in length,
    with one propagation for all of them (numpy's per-call overhead, not the arrays'
    size, is what a cycle's few small batches cost).

    Each tube is exactly the one its own call gives. Shorter schedules are padded with
    zero inputs to the longest N; the sets of step k depend only on the inputs of steps
    <= k (prefix sums and elementwise terms, row by row), so the first N_i steps are the
    same numbers, and the columns of an N_i-step generator matrix are a subset of the
    longer one's: the others are the speed and θ generators of steps >= N_i, which are
    zero at every step k < N_i (they enter at step j + 1). The padded steps are dropped
    unseen (overflow there, or in any other batch, never reaches a tube)."""
    if len(batches) == 1:
        b = batches[0]
        return [reach_tube_unchecked(b.x0, b.u, b.x_radius, b.du, b.W, dt, int(b.u.shape[1]), b.footprint,
                                     max_order, pos_generators, t_start, b.nominal)]
    n_max = max(int(b.u.shape[1]) for b in batches)

    def padded(a: FloatArray) -> FloatArray:
        if a.shape[1] == n_max:
            return a
        out = np.zeros((a.shape[0], n_max, 2))
        out[:, : a.shape[1]] = a
        return out

    sets = unicycle_sets(np.concatenate([b.x0 for b in batches]), np.concatenate([padded(b.u) for b in batches]),
                         np.concatenate([padded(b.du) for b in batches]),
                         np.concatenate([b.x_radius for b in batches]), np.concatenate([b.W for b in batches]),
                         dt, n_max, point_sets=False)
    out = []
    start = 0
    for b in batches:
        rows, n = slice(start, start + b.u.shape[0]), int(b.u.shape[1])
        start = rows.stop
        cols = _columns_of(n, n_max)
        ic = sets.interval_c[rows, :n]
        iG = sets.interval_G[rows, :n] if cols is None else sets.interval_G[rows, :n][..., cols]
        out.append(_tube_of_sets(np.ascontiguousarray(ic), np.ascontiguousarray(iG), b.u, b.x_radius, dt, n,
                                 b.footprint, max_order, pos_generators, t_start, b.nominal))
    return out


def _columns_of(n: int, n_max: int) -> NDArray[np.int64] | None:
    """Columns of an `n_max`-step interval generator matrix (2 n_max + 5) that make the
    `n`-step one (2 n + 5), in its order (:mod:`.unicycle`): the two box columns, the
    speed generators j < n, the θ generators i <= n, then -g/2 and ρb/2. None: all."""
    if n == n_max:
        return None
    return np.concatenate([np.arange(2 + n), np.arange(2 + n_max, 3 + n_max + n), [3 + 2 * n_max, 4 + 2 * n_max]])


def _with_footprints(point_G: FloatArray, ic: FloatArray, iG: FloatArray, n_rows: int,
                     footprint: Footprint | None | Sequence[tuple[int, Footprint | None]]) -> FloatArray:
    """The body sets' generators: each row's reduced position generators `point_G`, then
    its footprint's (zero columns where a row's footprint has fewer, or has none)."""
    groups = [(n_rows, footprint)] if not isinstance(footprint, Sequence) else list(footprint)
    spans: dict[Footprint, list[slice]] = {}  # the rows of each distinct footprint
    start = 0
    for count, fp in groups:
        if fp is not None:
            spans.setdefault(fp, []).append(slice(start, start + count))
        start += count
    if not spans:
        return point_G
    # A footprint whose set is the same at every heading (a Disc) has the same columns in
    # every set of its rows; only a heading-aware one needs the sets' heading intervals.
    fixed: list[tuple[slice, FloatArray]] = []
    gathered: list[tuple[NDArray[np.int64], FloatArray]] = []
    heading: tuple[FloatArray, FloatArray] | None = None
    for fp, sls in spans.items():
        same = heading_free_generators(fp)
        if same is not None:
            fixed.extend((sl, same) for sl in sls)
            continue
        if heading is None:  # centre and radius of every set's θ
            heading = (ic[..., 2], np.abs(iG[..., 2, :]).sum(axis=-1))
        # one footprint_generators call per distinct footprint (rows gathered, then scattered back)
        idx = np.concatenate([np.arange(sl.start, sl.stop) for sl in sls])
        gathered.append((idx, footprint_generators(fp, heading[0][idx], heading[1][idx])))
    m = point_G.shape[-1]
    width = max(g.shape[-1] for _, g in [*fixed, *gathered])
    out = np.zeros(point_G.shape[:-1] + (m + width,))
    out[..., :m] = point_G
    for sl, g in fixed:
        out[sl, ..., m : m + g.shape[-1]] = g
    for idx, g in gathered:
        out[idx, ..., m : m + g.shape[-1]] = g
    return out


def _tube_of_sets(
    ic: FloatArray,
    iG: FloatArray,
    u: FloatArray,
    x_radius: FloatArray,
    dt: float,
    steps: int,
    footprint: Footprint | None | Sequence[tuple[int, Footprint | None]],
    max_order: int | None,
    pos_generators: int,
    t_start: float,
    nominal: FloatArray | None,
) -> Tube:
    """The tube of the unreduced interval sets (ic, iG) (:func:`reach_tube_unchecked`)."""
    if max_order is None:
        c3, G3 = ic, iG
    else:
        c3, G3 = reduce_girard_batched(ic, iG, max_order)
    pc = ic[..., :2]
    _, point_G = reduce_girard_batched(pc, iG[..., :2, :], pos_generators)
    pG = _with_footprints(point_G, ic, iG, u.shape[0], footprint)
    if not (np.isfinite(pc).all() and np.isfinite(pG).all()):
        # An overflow (finite inputs can still overflow: an initial set grown over an age of
        # 1e200 s, σ_θ of 1e155 squared) would give NaN sets, and NaN meets nothing: a team
        # mate's NaN tube passed η_int and the next robot was approved toward it. The one
        # check every tube passes through; the caller fails closed (gate error: HOLD).
        raise ReachInputError("x_radius", "a state, initial set and inputs whose tube stays finite",
                              f"non-finite sets (initial half-widths up to {float(np.max(np.abs(x_radius))):.3g})")
    k = np.arange(steps, dtype=np.float64)
    return Tube(
        t0=t_start + k * dt,
        t1=t_start + (k + 1.0) * dt,
        centers=c3,
        generators=G3,
        pos_centers=np.ascontiguousarray(pc),
        pos_generators=pG,
        inputs=np.array(nominal if nominal is not None else (u if u.ndim == 2 else u[:, 0]), copy=True),
        point_generators=point_G,
    )
