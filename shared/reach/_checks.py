"""Shared argument validation for the public entry points (no numerics here)."""

from __future__ import annotations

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


def positive_float(value: Any, argument: str) -> float:
    """A finite float strictly greater than zero."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ReachInputError(argument, "a positive finite number", repr(value)) from exc
    if not np.isfinite(x) or x <= 0.0:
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
