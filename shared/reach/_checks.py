"""Shared argument validation for the public entry points (no numerics here)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._errors import ReachInputError

FloatArray = NDArray[np.float64]


def as_float_array(
    value: Any, argument: str, *, shape: tuple[int | None, ...] | None = None, min_ndim: int = 0
) -> FloatArray:
    """Convert ``value`` to a finite float64 array, checking its shape.

    ``shape`` entries of ``None`` are wildcards; a leading ``...`` is not
    supported -- use ``min_ndim`` and check trailing axes with ``shape`` given
    as the *trailing* shape.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ReachInputError(argument, "a numeric array", type(value).__name__) from exc
    if arr.ndim < min_ndim:
        raise ReachInputError(
            argument, f"an array with at least {min_ndim} dimension(s)", f"shape {arr.shape}"
        )
    if shape is not None:
        if arr.ndim < len(shape):
            raise ReachInputError(argument, f"trailing shape {_fmt(shape)}", f"shape {arr.shape}")
        trailing = arr.shape[arr.ndim - len(shape) :]
        for want, have in zip(shape, trailing, strict=True):
            if want is not None and want != have:
                raise ReachInputError(
                    argument, f"trailing shape {_fmt(shape)}", f"shape {arr.shape}"
                )
    if not np.all(np.isfinite(arr)):
        raise ReachInputError(argument, "finite values (no NaN or inf)", "non-finite entries")
    return arr


def check_finite(
    value: Any, argument: str, *, shape: tuple[int | None, ...] | None = None, min_ndim: int = 0,
    nonneg: bool = False,
) -> None:
    """Raise unless ``value`` passes :func:`as_float_array` (and, with ``nonneg``,
    :func:`nonnegative`). Plain Python numbers and flat or nested tuples of them (what a
    spec holds, checked on every construction, several times a cycle) are checked
    without numpy; anything else, and anything the plain check doubts, takes the numpy
    path, which raises the error."""
    if not _plain_reals_ok(value, shape, min_ndim, nonneg):
        arr = as_float_array(value, argument, shape=shape, min_ndim=min_ndim)
        if nonneg:
            nonnegative(arr, argument)


def _plain_reals_ok(value: Any, shape: tuple[int | None, ...] | None, min_ndim: int, nonneg: bool) -> bool:
    """True only if `value` is a Python float/int, a tuple/list of them, or a non-empty
    tuple/list of equally long such tuples, all finite (and >= 0 with `nonneg`), whose
    shape has at least `min_ndim` axes and ends in `shape`."""
    flat: Any
    dims: tuple[int, ...]
    if type(value) in (float, int):
        flat, dims = (value,), ()
    elif type(value) not in (tuple, list):
        return False
    elif value and all(type(row) in (tuple, list) for row in value):
        width = len(value[0])
        if any(len(row) != width for row in value):
            return False
        flat, dims = [x for row in value for x in row], (len(value), width)
    else:
        flat, dims = value, (len(value),)
    if len(dims) < min_ndim:
        return False
    if shape is not None:
        if len(dims) < len(shape):
            return False
        trailing = dims[len(dims) - len(shape):]
        if any(want is not None and want != have for want, have in zip(shape, trailing, strict=True)):
            return False
    try:
        return all(type(x) in (float, int) and math.isfinite(x) and not (nonneg and x < 0) for x in flat)
    except OverflowError:  # an int beyond the float range: the numpy path decides
        return False


def positive_float(value: Any, argument: str) -> float:
    """A finite float strictly greater than zero."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ReachInputError(argument, "a positive finite number", repr(value)) from exc
    if not math.isfinite(x) or x <= 0.0:  # (x is a Python float: math, not numpy, on a scalar)
        raise ReachInputError(argument, "a positive finite number", repr(value))
    return x


def positive_int(value: Any, argument: str) -> int:
    """An integer >= 1 (bools rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise ReachInputError(argument, "an integer >= 1", repr(value))
    return int(value)


def nonnegative(arr: FloatArray, argument: str) -> FloatArray:
    """Reject negative entries."""
    if np.any(arr < 0.0):
        raise ReachInputError(argument, "non-negative values", f"min {float(arr.min())!r}")
    return arr


def _fmt(shape: tuple[int | None, ...]) -> str:
    return (
        "("
        + ", ".join("*" if s is None else str(s) for s in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )
