"""Robot footprints, as zonotope generators added to the 2-D position sets.

Frame: the footprint is centred on the state's reference point (p_x, p_y);
a rectangle's length axis is the body x axis (heading θ).  Units: metres,
radians.  Output generator arrays have shape (..., 2, k) (CORA convention).

Soundness (never inscribed):

* ``Disc(r)``: the regular 2k-gon zonotope with k equal generators at angles
  jπ/k and length ℓ = r / Σ_j |sin(jπ/k)|.  Its facet normals are the perps of
  its generators and its support in each of them is ℓ·Σ_j |sin(jπ/k)| = r, so
  every facet is tangent to the disc: the polygon *circumscribes* the disc.
* ``Rectangle(L, W, heading_aware=True)`` over a heading interval
  θ ∈ [θc − ρ, θc + ρ]: every body point s (|s| ≤ d = ½√(L²+W²)) lands at
  R(θ)s = R(θc)s + (R(θc+δ) − R(θc))s with ‖(R(θc+δ) − R(θc))s‖ = 2|sin(δ/2)|‖s‖
  ≤ 2 sin(min(ρ, π)/2)·d, so ∪_θ R(θ)Rect ⊆ R(θc)Rect ⊕ box(2 sin(ρ/2) d).  The
  alternative is the disc of radius d circumscribing the rectangle; per step
  the one with the smaller area is used (both are sound).
* ``Rectangle(..., heading_aware=False)``: the circumscribed disc of radius d.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ._errors import ReachInputError

__all__ = ["Disc", "Footprint", "Rectangle", "footprint_generators", "heading_free_generators"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Disc:
    """Circular footprint of ``radius`` metres, outer-approximated by a 2k-gon (k = ``n_generators``)."""

    radius: float
    n_generators: int = 4

    def __post_init__(self) -> None:
        if not np.isfinite(self.radius) or self.radius < 0:
            raise ReachInputError("radius", "a non-negative finite number of metres", self.radius)
        if isinstance(self.n_generators, bool) or int(self.n_generators) < 2:
            raise ReachInputError("n_generators", "an integer >= 2", self.n_generators)


@dataclass(frozen=True)
class Rectangle:
    """Rectangular footprint ``length`` (body x) × ``width`` (body y), centred on the reference point."""

    length: float
    width: float
    heading_aware: bool = True
    n_generators: int = 4

    def __post_init__(self) -> None:
        for name in ("length", "width"):
            val = getattr(self, name)
            if not np.isfinite(val) or val < 0:
                raise ReachInputError(name, "a non-negative finite number of metres", val)
        if isinstance(self.n_generators, bool) or int(self.n_generators) < 2:
            raise ReachInputError("n_generators", "an integer >= 2", self.n_generators)

    @property
    def circumradius(self) -> float:
        """Half-diagonal d = ½√(L² + W²)."""
        return 0.5 * float(np.hypot(self.length, self.width))


Footprint = Disc | Rectangle


def disc_generators(radius: float, k: int) -> FloatArray:
    """(2, k) generators of a regular 2k-gon circumscribing the disc of ``radius``."""
    return _disc_generators(float(radius), int(k)).copy()


@lru_cache(maxsize=64)
def _disc_generators(radius: float, k: int) -> FloatArray:
    ang = np.pi * np.arange(k) / k
    length = radius / np.abs(np.sin(ang)).sum()
    # Pad the length by a few ulps so that rounding never makes it inscribed.
    length = float(np.nextafter(length * (1.0 + 4.0 * np.finfo(np.float64).eps), np.inf))
    g = np.stack([np.cos(ang), np.sin(ang)]) * length
    g.flags.writeable = False
    return g


def heading_free_generators(fp: Footprint) -> FloatArray | None:
    """(2, k) generators of a footprint whose set is the same at every heading (a Disc, a
    Rectangle that is not heading-aware: its circumscribed disc), the columns
    :func:`footprint_generators` gives each set of it; None for a heading-aware
    Rectangle, whose set depends on the heading interval. Read-only (shared)."""
    if isinstance(fp, Disc):
        return _disc_generators(float(fp.radius), int(fp.n_generators))
    if not fp.heading_aware:
        return _circumscribed_disc(fp)
    return None


def footprint_generators(fp: Footprint, theta_c: FloatArray, theta_rad: FloatArray) -> FloatArray:
    """Generators (..., 2, k) of the footprint set over heading θ ∈ θc ± ρ.

    ``theta_c`` and ``theta_rad`` have the batch shape (...); the result has a
    fixed column count per footprint type (Disc: n_generators; Rectangle:
    max(4, n_generators)), padded with zeros where needed.
    """
    shape = np.shape(theta_c)
    if isinstance(fp, Disc):
        g = _disc_generators(float(fp.radius), int(fp.n_generators))
        return np.broadcast_to(g, shape + g.shape)
    d = fp.circumradius
    width = max(4, int(fp.n_generators))
    disc = _circumscribed_disc(fp)
    if not fp.heading_aware:
        return np.broadcast_to(disc, shape + disc.shape)
    th = np.asarray(theta_c, np.float64)
    rho = np.minimum(np.asarray(theta_rad, np.float64), np.pi)
    ct, st = np.cos(th), np.sin(th)
    hl, hw = 0.5 * fp.length, 0.5 * fp.width
    slack = 2.0 * np.sin(0.5 * rho) * d * (1.0 + 1e-12) + 1e-12
    rect = np.zeros(shape + (2, width))
    rect[..., 0, 0] = ct * hl
    rect[..., 1, 0] = st * hl
    rect[..., 0, 1] = -st * hw
    rect[..., 1, 1] = ct * hw
    rect[..., 0, 2] = slack
    rect[..., 1, 3] = slack
    use_rect = _area(rect) <= _area(np.broadcast_to(disc, rect.shape))
    return np.where(use_rect[..., None, None], rect, disc)


@lru_cache(maxsize=64)
def _circumscribed_disc(fp: Rectangle) -> FloatArray:
    """(2, max(4, k)) generators of the disc circumscribing the rectangle, zero-padded to
    the rectangle's column count (read-only: cached and shared)."""
    kd = int(fp.n_generators)
    disc = np.zeros((2, max(4, kd)))
    disc[:, :kd] = _disc_generators(fp.circumradius, kd)
    disc.flags.writeable = False
    return disc


def _area(G: FloatArray) -> FloatArray:
    """Area of 2-D zonotopes: 4 Σ_{i<j} |det(g_i, g_j)|."""
    det = G[..., 0, :, None] * G[..., 1, None, :] - G[..., 1, :, None] * G[..., 0, None, :]
    return 2.0 * np.abs(det).sum(axis=(-1, -2))
