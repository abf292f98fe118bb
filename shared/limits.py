"""NaN-proof comparisons for every refusal test (DESIGN rule 10: NaN refuses).

`if age > t_valid: refuse()` lets a NaN age through, because every comparison with NaN
is false. Every gate, the command service and the robot agents instead ask whether a
value is *admissible* and refuse when it is not:

    if not at_most(age, t_valid):
        return refuse("stale_command")

Each predicate is true only when every argument is a real, finite number (bools and
None are not numbers here) and the comparison holds, so NaN, ±Inf, None or a string
can only ever refuse. Never write a refusal test with a bare `<`/`>` on a value that
came from outside the process.
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = ["at_least", "at_most", "finite", "in_range"]


def finite(*values: object) -> bool:
    """True only when every value is a finite real number (not a bool, not None)."""
    for x in values:
        if type(x) is float:  # nearly every call: decided without the ABC check below
            if not math.isfinite(x):
                return False
            continue
        if isinstance(x, bool) or not isinstance(x, Real):
            return False
        if not math.isfinite(float(x)):
            return False
    return True


def at_most(value: object, limit: object) -> bool:
    """value ≤ limit, both finite; anything else is inadmissible."""
    return finite(value, limit) and float(value) <= float(limit)  # type: ignore[arg-type]


def at_least(value: object, limit: object) -> bool:
    """value ≥ limit, both finite; anything else is inadmissible."""
    return finite(value, limit) and float(value) >= float(limit)  # type: ignore[arg-type]


def in_range(value: object, low: object, high: object) -> bool:
    """low ≤ value ≤ high, all finite; anything else is inadmissible."""
    return finite(value, low, high) and float(low) <= float(value) <= float(high)  # type: ignore[arg-type]
