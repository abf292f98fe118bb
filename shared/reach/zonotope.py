"""Batched zonotopes ⟨c, G⟩ = {c + G β : β ∈ [-1, 1]^m}.

Conventions (CORA): the center ``c`` has shape ``(..., n)`` and the generator
matrix ``G`` has shape ``(..., n, m)`` with generators as *columns*; leading
axes are batch axes (candidates, steps, ...) and broadcast like numpy.  Units
and frame are those of the caller (here: world frame, metres and radians).

Public functions validate their arguments once (shape, finiteness) and raise
:class:`~shared.reach.ReachInputError`; they then call the private, vectorised
kernels (``_k_*``), which the rest of the package calls directly.  No function
here loops in Python over generators or batch elements.

Algorithms and sources:

* linear map and Minkowski sum: closed form (Kühn 1998; CORA ``mtimes``/``plus``).
* order reduction: Girard 2005, "Reachability of uncertain linear systems using
  zonotopes", HSCC, Sec. 3.4 -- generators are ranked by ‖g‖₁ − ‖g‖∞, the
  lowest ranked are replaced by their interval hull (a box), which only
  enlarges the set (CORA ``reduce(Z, 'girard')``).
* convex-hull enclosure of two zonotopes with equal generator count: CORA
  ``enclose`` (Girard 2005, Sec. 3.2; Althoff 2010 thesis, Prop. 3.7).
* support function, interval hull: h(d) = dᵀc + ‖Gᵀd‖₁.
* point containment (n = 2, 3): exact half-space representation through facet
  normals (Althoff 2010 thesis, Thm. 2.1 -- normals of (n−1)-subsets of
  generators), extended by axis directions to cover degenerate zonotopes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array, nonnegative, positive_int
from ._errors import ReachInputError
from ._lazy import lazy_module

# The compiled loops (numba), imported when a reduction first runs.
_kernels = lazy_module(f"{__package__}._kernels")

__all__ = [
    "Zonotope",
    "add_box",
    "contains_points",
    "enclose",
    "interval_hull",
    "linear_map",
    "minkowski_sum",
    "polygon_vertices",
    "project",
    "reduce_girard",
    "support",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class Zonotope:
    """A batch of zonotopes: ``c`` (..., n), ``G`` (..., n, m).

    The constructor validates shapes and finiteness; use :meth:`from_box` for
    axis-aligned boxes.
    """

    c: FloatArray
    G: FloatArray

    def __post_init__(self) -> None:
        c = as_float_array(self.c, "c", min_ndim=1)
        G = as_float_array(self.G, "G", min_ndim=2)
        if G.shape[-2] != c.shape[-1]:
            raise ReachInputError(
                "G", f"shape (..., {c.shape[-1]}, m) matching c's dimension", f"shape {G.shape}"
            )
        try:
            np.broadcast_shapes(c.shape[:-1], G.shape[:-2])
        except ValueError as exc:
            raise ReachInputError(
                "G", f"batch shape broadcastable with c's {c.shape[:-1]}", G.shape[:-2]
            ) from exc
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "G", G)

    @classmethod
    def from_box(cls, center: ArrayLike, radius: ArrayLike) -> Zonotope:
        """Axis-aligned box ``center ± radius`` (radius >= 0) as a zonotope with n generators."""
        c = as_float_array(center, "center", min_ndim=1)
        r = nonnegative(as_float_array(radius, "radius", min_ndim=1), "radius")
        if r.shape[-1] != c.shape[-1]:
            raise ReachInputError("radius", f"trailing dimension {c.shape[-1]}", f"shape {r.shape}")
        return cls(c, _k_diag(r))

    @classmethod
    def _unchecked(cls, c: FloatArray, G: FloatArray) -> Zonotope:
        z = object.__new__(cls)
        object.__setattr__(z, "c", c)
        object.__setattr__(z, "G", G)
        return z

    @property
    def dim(self) -> int:
        """State dimension n."""
        return int(self.c.shape[-1])

    @property
    def n_generators(self) -> int:
        """Generator count m."""
        return int(self.G.shape[-1])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Broadcast batch shape of ``c`` and ``G``."""
        return tuple(np.broadcast_shapes(self.c.shape[:-1], self.G.shape[:-2]))


# --------------------------------------------------------------------------
# kernels (no validation)
# --------------------------------------------------------------------------


def _k_diag(r: FloatArray) -> FloatArray:
    """(..., n) radii -> (..., n, n) diagonal generator matrices."""
    n = r.shape[-1]
    return r[..., :, None] * np.eye(n)


def reduce_girard_batched(
    c: FloatArray, G: FloatArray, max_generators: int
) -> tuple[FloatArray, FloatArray]:
    """Girard 2005 reduction to at most ``max_generators`` (>= n) columns.

    The boxed remainder is computed as Σ|G| − Σ|G_kept| (cheaper than gathering
    the rest) and padded by 1e-12 relative to Σ|G| against cancellation, so
    the box is never smaller than the interval hull of the removed generators.
    """
    n, m = G.shape[-2], G.shape[-1]
    if m <= max_generators:
        return c, G
    keep = max_generators - n
    if keep <= 0:
        return c, _k_diag(np.abs(G).sum(axis=-1))
    flat = np.ascontiguousarray(G, dtype=np.float64).reshape(-1, n, m)
    # The generators kept are numpy's argpartition of the scores, as ever (its choice
    # among equal scores and the order it returns them in are its own); the compiled
    # loops compute the scores and assemble that choice with the box of the others.
    kept = np.argpartition(_kernels.girard_rank_keys(flat), keep - 1, axis=-1)[:, :keep]
    return c, _kernels.girard_reduced(flat, kept).reshape(G.shape[:-1] + (keep + n,))


def _k_support(c: FloatArray, G: FloatArray, d: FloatArray) -> FloatArray:
    """Support h(d) = dᵀc + ‖Gᵀd‖₁ for directions d (..., k, n) -> (..., k)."""
    return np.einsum("...kn,...n->...k", d, c) + np.abs(d @ G).sum(axis=-1)


def _k_enclose(
    c1: FloatArray, G1: FloatArray, c2: FloatArray, G2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """CORA ``enclose``: ⟨(c1+c2)/2, [(G1+G2)/2, (c1−c2)/2, (G1−G2)/2]⟩ ⊇ conv(Z1 ∪ Z2)."""
    c = 0.5 * (c1 + c2)
    G1b, G2b = np.broadcast_arrays(G1, G2)
    dc = 0.5 * (c1 - c2)
    dc_b = np.broadcast_to(dc[..., :, None], G1b.shape[:-1] + (1,))
    return c, np.concatenate([0.5 * (G1b + G2b), dc_b, 0.5 * (G1b - G2b)], axis=-1)


def _k_facet_normals_2d(G: FloatArray) -> FloatArray:
    """Unit normals (..., m + 2, 2): perp of each generator, plus the two axes.

    A zero generator yields a zero 'normal', whose test |0| <= h is vacuous.
    The axes make the test exact for degenerate (segment/point) zonotopes.
    """
    perp = np.stack([-G[..., 1, :], G[..., 0, :]], axis=-1)  # (..., m, 2)
    norm = np.sqrt((perp * perp).sum(axis=-1, keepdims=True))
    perp = np.where(norm > 0.0, perp / np.where(norm > 0.0, norm, 1.0), 0.0)
    axes = np.broadcast_to(np.eye(2), perp.shape[:-2] + (2, 2))
    return np.concatenate([perp, axes], axis=-2)


def _k_facet_normals_3d(G: FloatArray) -> FloatArray:
    """Unit normals (..., m(m−1)/2 + 3, 3): cross products of generator pairs plus axes.

    For a full-dimensional zonotope in R³ every facet normal is the cross
    product of two generators (Althoff 2010, Thm. 2.1).  Adding the axes and
    the generators' own directions covers lower-dimensional sets.
    """
    m = G.shape[-1]
    i, j = np.triu_indices(m, k=1)
    gi = np.moveaxis(G[..., :, i], -2, -1)
    gj = np.moveaxis(G[..., :, j], -2, -1)
    cr = np.cross(gi, gj)
    gd = np.moveaxis(G, -2, -1)
    dirs = np.concatenate([cr, gd, np.broadcast_to(np.eye(3), cr.shape[:-2] + (3, 3))], axis=-2)
    norm = np.sqrt((dirs * dirs).sum(axis=-1, keepdims=True))
    scale = np.max(norm, axis=-2, keepdims=True)
    ok = norm > 1e-12 * np.maximum(scale, 1e-300)
    return np.where(ok, dirs / np.where(ok, norm, 1.0), 0.0)


def _k_contains_points(c: FloatArray, G: FloatArray, p: FloatArray, tol: float) -> BoolArray:
    """p (..., P, n) ∈ ⟨c, G⟩ (..., n) / (..., n, m); returns (..., P)."""
    n = c.shape[-1]
    if n == 2:
        N = _k_facet_normals_2d(G)
    elif n == 3:
        N = _k_facet_normals_3d(G)
    else:  # pragma: no cover - guarded by the public entry point
        raise NotImplementedError
    h = np.abs(N @ G).sum(axis=-1)  # (..., K)
    d = p - c[..., None, :]  # (..., P, n)
    proj = d @ np.swapaxes(N, -1, -2)  # (..., P, K)
    return bool_all(np.abs(proj) <= h[..., None, :] + tol, axis=-1)


def bool_all(a: BoolArray, axis: int) -> BoolArray:
    """``np.all`` along ``axis`` (kept separate so type checkers see a bool array)."""
    return np.asarray(np.all(a, axis=axis), dtype=np.bool_)


def _k_polygon_vertices(c: FloatArray, G: FloatArray) -> FloatArray:
    """Vertices (..., 2m, 2) of 2-D zonotopes in counter-clockwise order.

    Sorted-angle construction: flip every generator into the upper half-plane,
    sort by angle; the lowest vertex is c − Σg, then walk +2g in angle order
    and −2g in the same order (Althoff 2010, Sec. 2.2.1).  Zero generators give
    repeated vertices.
    """
    g = np.moveaxis(G, -2, -1)  # (..., m, 2)
    flip = (g[..., 1] < 0.0) | ((g[..., 1] == 0.0) & (g[..., 0] < 0.0))
    g = np.where(flip[..., None], -g, g)
    ang = np.arctan2(g[..., 1], g[..., 0])
    order = np.argsort(ang, axis=-1, kind="stable")
    g = np.take_along_axis(g, order[..., None], axis=-2)
    start = c[..., None, :] - g.sum(axis=-2, keepdims=True)
    steps = np.concatenate([2.0 * g, -2.0 * g], axis=-2)
    path = np.cumsum(steps, axis=-2)
    verts = np.concatenate([start, start + path[..., :-1, :]], axis=-2)
    return np.asarray(verts, dtype=np.float64)


# --------------------------------------------------------------------------
# public entry points (validate once, then dispatch)
# --------------------------------------------------------------------------


def _require(z: Any, argument: str) -> Zonotope:
    if not isinstance(z, Zonotope):
        raise ReachInputError(argument, "a Zonotope", type(z).__name__)
    return z


def linear_map(z: Zonotope, A: ArrayLike) -> Zonotope:
    """Image ``A Z = ⟨A c, A G⟩`` for A of shape (..., k, n)."""
    z = _require(z, "z")
    A_arr = as_float_array(A, "A", min_ndim=2)
    if A_arr.shape[-1] != z.dim:
        raise ReachInputError("A", f"shape (..., k, {z.dim})", f"shape {A_arr.shape}")
    c = np.einsum("...kn,...n->...k", A_arr, z.c)
    return Zonotope._unchecked(c, A_arr @ z.G)


def minkowski_sum(z1: Zonotope, z2: Zonotope) -> Zonotope:
    """``Z1 ⊕ Z2 = ⟨c1 + c2, [G1, G2]⟩`` (batch axes broadcast)."""
    z1 = _require(z1, "z1")
    z2 = _require(z2, "z2")
    if z1.dim != z2.dim:
        raise ReachInputError("z2", f"dimension {z1.dim}", z2.dim)
    shape = np.broadcast_shapes(z1.batch_shape, z2.batch_shape)
    G1 = np.broadcast_to(z1.G, shape + z1.G.shape[-2:])
    G2 = np.broadcast_to(z2.G, shape + z2.G.shape[-2:])
    return Zonotope._unchecked(z1.c + z2.c, np.concatenate([G1, G2], axis=-1))


def add_box(z: Zonotope, radius: ArrayLike) -> Zonotope:
    """``Z ⊕ [−r, r]`` for radii r (..., n) >= 0 (appends n axis generators)."""
    z = _require(z, "z")
    r = nonnegative(as_float_array(radius, "radius", min_ndim=1), "radius")
    if r.shape[-1] != z.dim:
        raise ReachInputError("radius", f"trailing dimension {z.dim}", f"shape {r.shape}")
    return minkowski_sum(z, Zonotope._unchecked(np.zeros(z.dim), _k_diag(r)))


def reduce_girard(z: Zonotope, max_generators: int) -> Zonotope:
    """Girard (2005) order reduction to at most ``max_generators`` columns (>= n).

    Keeps the ``max_generators − n`` generators with the largest ‖g‖₁ − ‖g‖∞
    and replaces the others by their interval hull (n axis generators).  The
    result contains the input (Girard 2005, Sec. 3.4).
    """
    z = _require(z, "z")
    k = positive_int(max_generators, "max_generators")
    if k < z.dim:
        raise ReachInputError("max_generators", f"an integer >= the dimension {z.dim}", k)
    c, G = reduce_girard_batched(z.c, z.G, k)
    return Zonotope._unchecked(c, G)


def interval_hull(z: Zonotope) -> tuple[FloatArray, FloatArray]:
    """Tightest axis-aligned box ``(lo, hi)`` containing Z: c ± Σ|g|."""
    z = _require(z, "z")
    r = np.abs(z.G).sum(axis=-1)
    return z.c - r, z.c + r


def support(z: Zonotope, directions: ArrayLike) -> FloatArray:
    """Support function h_Z(d) = max_{x∈Z} dᵀx for d of shape (n,) or (..., k, n)."""
    z = _require(z, "z")
    d = as_float_array(directions, "directions", min_ndim=1)
    if d.shape[-1] != z.dim:
        raise ReachInputError("directions", f"trailing dimension {z.dim}", f"shape {d.shape}")
    if d.ndim == 1:
        return _k_support(z.c, z.G, d[None, :])[..., 0]
    return _k_support(z.c, z.G, d)


def project(z: Zonotope, dims: tuple[int, ...] = (0, 1)) -> Zonotope:
    """Projection onto the coordinates ``dims`` (rows of c and G)."""
    z = _require(z, "z")
    idx = list(dims)
    if not idx or any((not isinstance(i, (int, np.integer))) or i < 0 or i >= z.dim for i in idx):
        raise ReachInputError("dims", f"indices in [0, {z.dim})", dims)
    return Zonotope._unchecked(z.c[..., idx], z.G[..., idx, :])


def enclose(z1: Zonotope, z2: Zonotope) -> Zonotope:
    """Zonotope containing conv(Z1 ∪ Z2) for equal generator counts (CORA ``enclose``).

    ``⟨(c1+c2)/2, [(G1+G2)/2, (c1−c2)/2, (G1−G2)/2]⟩``: every convex
    combination (1−λ)(c1+G1β) + λ(c2+G2β) is the point with coefficients
    (β, 1−2λ, (1−2λ)β), all in [−1, 1] (Girard 2005, Sec. 3.2).
    """
    z1 = _require(z1, "z1")
    z2 = _require(z2, "z2")
    if z1.dim != z2.dim or z1.n_generators != z2.n_generators:
        raise ReachInputError(
            "z2",
            f"dimension {z1.dim} and {z1.n_generators} generators",
            f"{z2.dim} and {z2.n_generators}",
        )
    c, G = _k_enclose(z1.c, z1.G, z2.c, z2.G)
    return Zonotope._unchecked(c, G)


def contains_points(z: Zonotope, points: ArrayLike, *, tol: float = 1e-9) -> BoolArray:
    """Exact membership of points (..., P, n) in 2-D or 3-D zonotopes, up to ``tol``.

    Returns a (..., P) boolean array; ``tol`` (>= 0, in the units of the
    state) widens every half-space, so ``True`` means "inside or within tol".
    """
    z = _require(z, "z")
    if z.dim not in (2, 3):
        raise ReachInputError("z", "a 2-D or 3-D zonotope", f"dimension {z.dim}")
    p = as_float_array(points, "points", min_ndim=2)
    if p.shape[-1] != z.dim:
        raise ReachInputError("points", f"shape (..., P, {z.dim})", f"shape {p.shape}")
    if not np.isfinite(tol) or tol < 0:
        raise ReachInputError("tol", "a non-negative finite number", tol)
    return _k_contains_points(z.c, z.G, p, float(tol))


def polygon_vertices(z: Zonotope) -> FloatArray:
    """Counter-clockwise vertices (..., 2m, 2) of 2-D zonotopes (sorted-angle construction)."""
    z = _require(z, "z")
    if z.dim != 2:
        raise ReachInputError("z", "a 2-D zonotope", f"dimension {z.dim}")
    return _k_polygon_vertices(z.c, z.G)
