"""Footprints are outer approximations: they contain the body for every heading in the interval."""

from __future__ import annotations

import numpy as np
import pytest

from shared.reach import (
    Disc,
    ReachInputError,
    Rectangle,
    Zonotope,
    contains_points,
    footprint_generators,
)


@pytest.mark.parametrize("k", [2, 3, 4, 6, 8])
def test_disc_polygon_circumscribes_the_disc(k: int) -> None:
    G = footprint_generators(Disc(0.37, n_generators=k), np.zeros(()), np.zeros(()))
    a = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
    circle = 0.37 * np.stack([np.cos(a), np.sin(a)], axis=-1)
    assert contains_points(Zonotope(np.zeros(2), G), circle, tol=0.0).all()
    # tangent: the support in the facet normals equals the radius (never inscribed, not much bigger)
    n = np.stack([-G[1], G[0]], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    assert np.allclose(np.abs(n @ G).sum(axis=-1), 0.37, atol=1e-12)


@pytest.mark.parametrize("heading_aware", [True, False])
def test_rectangle_over_heading_interval_contains_all_rotations(
    heading_aware: bool, rng: np.random.Generator
) -> None:
    fp = Rectangle(0.9, 0.5, heading_aware=heading_aware)
    for _ in range(50):
        thc = rng.uniform(-4, 4)
        rho = rng.choice([0.0, rng.uniform(0, 0.3), rng.uniform(0, 3.5)])
        G = footprint_generators(fp, np.array(thc), np.array(rho))
        th = thc + rho * np.linspace(-1, 1, 41)
        corners = np.array([[0.45, 0.25], [0.45, -0.25], [-0.45, 0.25], [-0.45, -0.25]])
        c, s = np.cos(th), np.sin(th)
        pts = np.einsum(
            "tij,bj->tbi", np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2), corners
        )
        assert contains_points(Zonotope(np.zeros(2), G), pts.reshape(-1, 2), tol=1e-12).all()


def test_footprints_reject_negative_sizes() -> None:
    with pytest.raises(ReachInputError, match="radius"):
        Disc(-0.1)
    with pytest.raises(ReachInputError, match="width"):
        Rectangle(1.0, -0.2)
