"""Interval cos/sin: outward bounds, exact extrema at multiples of π/2."""

from __future__ import annotations

import numpy as np
import pytest

from shared.reach import (
    ReachInputError,
    interval,
    interval_add,
    interval_cos,
    interval_mul,
    interval_sin,
)


def test_cos_and_sin_bounds_contain_every_sample(rng: np.random.Generator) -> None:
    lo = rng.uniform(-10, 10, size=4000)
    width = rng.exponential(0.8, size=4000)
    x = interval(lo, lo + width)
    c, s = interval_cos(x), interval_sin(x)
    t = lo[:, None] + width[:, None] * np.linspace(0, 1, 201)[None, :]
    assert np.all(c.lo[:, None] <= np.cos(t)) and np.all(np.cos(t) <= c.hi[:, None])
    assert np.all(s.lo[:, None] <= np.sin(t)) and np.all(np.sin(t) <= s.hi[:, None])
    # and they are tight: the sampled extrema are within the sampling resolution
    step = width / 200
    assert np.all(c.hi - np.cos(t).max(axis=1) <= step**2 + 1e-12)
    assert np.all(np.sin(t).min(axis=1) - s.lo <= step**2 + 1e-12)


@pytest.mark.parametrize(
    ("lo", "hi", "cos_range", "sin_range"),
    [
        (-0.1, 0.1, (np.cos(0.1), 1.0), (-np.sin(0.1), np.sin(0.1))),
        (np.pi / 2 - 0.1, np.pi / 2 + 0.1, (-np.sin(0.1), np.sin(0.1)), (np.cos(0.1), 1.0)),
        (np.pi - 0.2, np.pi + 0.1, (-1.0, -np.cos(0.2)), (-np.sin(0.1), np.sin(0.2))),
        (-np.pi / 2 - 0.1, -np.pi / 2 + 0.3, (-np.sin(0.1), np.sin(0.3)), (-1.0, -np.cos(0.3))),
        (0.0, 7.0, (-1.0, 1.0), (-1.0, 1.0)),
        (2 * np.pi, 2 * np.pi, (1.0, 1.0), (0.0, 0.0)),
    ],
)
def test_extrema_at_multiples_of_half_pi(
    lo: float, hi: float, cos_range: tuple, sin_range: tuple
) -> None:
    x = interval(lo, hi)
    c, s = interval_cos(x), interval_sin(x)
    assert c.lo <= cos_range[0] + 1e-15 and c.hi >= cos_range[1] - 1e-15
    assert abs(c.lo - cos_range[0]) < 1e-9 and abs(c.hi - cos_range[1]) < 1e-9
    assert s.lo <= sin_range[0] + 1e-15 and s.hi >= sin_range[1] - 1e-15
    assert abs(s.lo - sin_range[0]) < 1e-9 and abs(s.hi - sin_range[1]) < 1e-9


def test_add_and_mul_contain_all_products(rng: np.random.Generator) -> None:
    a = interval(*np.sort(rng.normal(size=(2, 500)), axis=0))
    b = interval(*np.sort(rng.normal(size=(2, 500)), axis=0))
    s, p = interval_add(a, b), interval_mul(a, b)
    u = rng.uniform(size=(2, 500, 50))
    x = a.lo[:, None] + (a.hi - a.lo)[:, None] * u[0]
    y = b.lo[:, None] + (b.hi - b.lo)[:, None] * u[1]
    assert np.all((s.lo[:, None] <= x + y) & (x + y <= s.hi[:, None]))
    assert np.all((p.lo[:, None] <= x * y) & (x * y <= p.hi[:, None]))


def test_interval_rejects_reversed_bounds() -> None:
    with pytest.raises(ReachInputError, match="hi"):
        interval(1.0, 0.0)


def test_sup_abs_cos_sin_matches_the_interval_functions(rng: np.random.Generator) -> None:
    from shared.reach import interval_abs_max, sup_abs_cos_sin

    lo = rng.uniform(-8, 8, size=5000)
    lo[:200] = np.pi / 2 * rng.integers(-5, 5, size=200)  # endpoints exactly at multiples of π/2
    x = interval(lo, lo + rng.exponential(0.5, size=5000) * (rng.uniform(size=5000) < 0.9))
    c, s = sup_abs_cos_sin(x)
    assert np.all(c >= interval_abs_max(interval_cos(x)) - 1e-12)
    assert np.all(s >= interval_abs_max(interval_sin(x)) - 1e-12)
    assert np.allclose(c, interval_abs_max(interval_cos(x)), atol=1e-9)
    assert np.allclose(s, interval_abs_max(interval_sin(x)), atol=1e-9)
