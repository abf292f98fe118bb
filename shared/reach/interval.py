"""Vectorised interval arithmetic for Lagrange-remainder bounds.

Conventions: an interval is a pair of float64 arrays ``(lo, hi)`` of the same
(broadcastable) shape with ``lo <= hi`` elementwise; units are whatever the
caller uses (radians for the trigonometric functions).  All operations are
elementwise over the batch axes and return *outward* bounds: the true range of
the operation over the input box is contained in the returned interval.

Outward rounding: results of ``cos``/``sin`` are padded by ``TRIG_PAD`` (a few
hundred ulps of 1.0) and clipped to [-1, 1]; ``add``/``mul`` are padded by one
ulp with :func:`numpy.nextafter`.  This is the interval arithmetic used by
CORA's ``interval`` class for the Lagrange remainder of the conservative
linearisation (Althoff, Stursberg, Buss 2008, "Reachability analysis of
nonlinear systems with uncertain parameters using conservative linearization",
CDC 2008, Sec. III).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array
from ._errors import ReachInputError

__all__ = [
    "TRIG_PAD",
    "Interval",
    "interval",
    "interval_abs_max",
    "interval_add",
    "interval_cos",
    "interval_mul",
    "interval_sin",
    "sup_abs_cos_sin",
]

FloatArray = NDArray[np.float64]

#: Outward pad of every cos/sin result (libm is within an ulp; see the module docstring).
TRIG_PAD = 1e-13
_TWO_PI = 2.0 * np.pi


class Interval(NamedTuple):
    """Closed interval ``[lo, hi]`` (elementwise, batched)."""

    lo: FloatArray
    hi: FloatArray


def interval(lo: ArrayLike, hi: ArrayLike) -> Interval:
    """Validated constructor: finite arrays with ``lo <= hi`` elementwise."""
    lo_a = as_float_array(lo, "lo")
    hi_a = as_float_array(hi, "hi")
    try:
        lo_b, hi_b = np.broadcast_arrays(lo_a, hi_a)
    except ValueError as exc:
        raise ReachInputError(
            "hi", f"a shape broadcastable with lo {lo_a.shape}", hi_a.shape
        ) from exc
    if np.any(lo_b > hi_b):
        raise ReachInputError("hi", "hi >= lo elementwise", "hi < lo somewhere")
    return Interval(lo_b.astype(np.float64), hi_b.astype(np.float64))


def interval_add(a: Interval, b: Interval) -> Interval:
    """``a + b`` with one-ulp outward rounding."""
    return Interval(
        np.nextafter(a.lo + b.lo, -np.inf),
        np.nextafter(a.hi + b.hi, np.inf),
    )


def interval_mul(a: Interval, b: Interval) -> Interval:
    """``a * b``: min/max of the four endpoint products, one-ulp outward."""
    p = np.stack(np.broadcast_arrays(a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi))
    return Interval(np.nextafter(p.min(axis=0), -np.inf), np.nextafter(p.max(axis=0), np.inf))


def interval_cos(x: Interval) -> Interval:
    """Range of ``cos`` over ``[lo, hi]``, exact up to outward padding.

    The maximum is 1 iff the interval contains a multiple of 2π, the minimum is
    -1 iff it contains an odd multiple of π; otherwise the extrema are at the
    endpoints (cos is monotone between consecutive multiples of π).  Intervals
    of width >= 2π give [-1, 1].
    """
    lo, hi = np.broadcast_arrays(np.asarray(x.lo, np.float64), np.asarray(x.hi, np.float64))
    c_lo = np.cos(lo)
    c_hi = np.cos(hi)
    # Multiples are detected on slightly widened intervals: if rounding in the
    # division hides a multiple right at an endpoint, the endpoint value is
    # within TRIG_PAD of the extremum anyway, so the padded result is sound.
    has_max = np.ceil(lo / _TWO_PI) <= np.floor(hi / _TWO_PI)
    has_min = np.ceil((lo - np.pi) / _TWO_PI) <= np.floor((hi - np.pi) / _TWO_PI)
    wide = (hi - lo) >= _TWO_PI
    out_hi = np.where(has_max | wide, 1.0, np.maximum(c_lo, c_hi))
    out_lo = np.where(has_min | wide, -1.0, np.minimum(c_lo, c_hi))
    return Interval(np.maximum(out_lo - TRIG_PAD, -1.0), np.minimum(out_hi + TRIG_PAD, 1.0))


def interval_sin(x: Interval) -> Interval:
    """Range of ``sin`` over ``[lo, hi]`` (``sin t = cos(t - π/2)``), outward."""
    shift = np.pi / 2.0
    # The shift is inexact in floating point; widen by the rounding error of
    # the subtraction before delegating (cos is 1-Lipschitz).
    lo = np.asarray(x.lo, np.float64) - shift
    hi = np.asarray(x.hi, np.float64) - shift
    slack = 4.0 * np.finfo(np.float64).eps * (np.abs(lo) + np.abs(hi) + 2.0)
    return interval_cos(Interval(lo - slack, hi + slack))


def interval_abs_max(x: Interval) -> FloatArray:
    """``max |t|`` over ``t in [lo, hi]``."""
    return np.maximum(np.abs(x.lo), np.abs(x.hi))


def sup_abs_cos_sin(x: Interval) -> tuple[FloatArray, FloatArray]:
    """``(max |cos t|, max |sin t|)`` over ``t ∈ [lo, hi]``, outward by ``TRIG_PAD``.

    |cos| peaks (= 1) at multiples of π, |sin| at odd multiples of π/2;
    otherwise both are monotone between those points and peak at an endpoint.
    Equals ``interval_abs_max(interval_cos(x))`` (resp. sin) in fewer operations.
    """
    lo = np.asarray(x.lo, np.float64)
    hi = np.asarray(x.hi, np.float64)
    has_c = np.ceil(lo / np.pi) <= np.floor(hi / np.pi)
    has_s = np.ceil(lo / np.pi - 0.5) <= np.floor(hi / np.pi - 0.5)
    c = np.where(has_c, 1.0, np.maximum(np.abs(np.cos(lo)), np.abs(np.cos(hi))) + TRIG_PAD)
    s = np.where(has_s, 1.0, np.maximum(np.abs(np.sin(lo)), np.abs(np.sin(hi))) + TRIG_PAD)
    return np.minimum(c, 1.0), np.minimum(s, 1.0)
