"""The refusal helpers admit only finite numbers for which the comparison holds."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from shared.limits import at_least, at_most, finite, in_range

anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.none(),
    st.booleans(),
    st.text(max_size=3),
)


def _real(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


@given(anything, anything)
def test_at_most_admits_only_finite_values_that_compare(x: object, lim: object) -> None:
    expected = _real(x) and _real(lim) and x <= lim  # type: ignore[operator]
    assert at_most(x, lim) is bool(expected)


@given(anything, anything)
def test_at_least_admits_only_finite_values_that_compare(x: object, lim: object) -> None:
    expected = _real(x) and _real(lim) and x >= lim  # type: ignore[operator]
    assert at_least(x, lim) is bool(expected)


@given(anything, anything, anything)
def test_in_range_admits_only_finite_values_inside(x: object, lo: object, hi: object) -> None:
    expected = _real(x) and _real(lo) and _real(hi) and lo <= x <= hi  # type: ignore[operator]
    assert in_range(x, lo, hi) is bool(expected)


def test_nan_and_infinity_always_refuse() -> None:
    for bad in (math.nan, math.inf, -math.inf, None, True, "1.0"):
        assert not at_most(bad, 1.0)
        assert not at_most(0.0, bad)
        assert not at_least(bad, 0.0)
        assert not in_range(bad, 0.0, 1.0)
        assert not finite(bad)
    assert finite(0, 1.5, -2)
