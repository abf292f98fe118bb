"""A robot's way ahead along its candidate path (world frame, metres).

Used by the reasoner's precedence between robots and by the reach gate's YIELD choice
(issue 12), so both read "the other robot's way" the same way. Pure, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from shapely.geometry import LineString, Point

Way = tuple[tuple[float, float], ...]


def way_ahead(path: Sequence[tuple[float, float]], here: tuple[float, float], goal: tuple[float, float] | None,
              lookahead_m: float) -> Way:
    """The next `lookahead_m` metres of `path` from its point nearest `here` (a straight
    line to `goal` when the path has fewer than two points; empty without either, or when
    nothing of the way is left)."""
    if len(path) >= 2:
        line = LineString(path)
        s0 = line.project(Point(here))
        pts = [line.interpolate(s0)]
        pts += [Point(c) for c in line.coords if s0 < line.project(Point(c)) < s0 + lookahead_m]
        pts.append(line.interpolate(min(line.length, s0 + lookahead_m)))
        out: list[tuple[float, float]] = [(float(p.x), float(p.y)) for p in pts]
    elif goal is not None:
        d = math.dist(here, goal)
        if d < 1e-9:
            return ()
        k = min(1.0, lookahead_m / d)
        out = [here, (here[0] + k * (goal[0] - here[0]), here[1] + k * (goal[1] - here[1]))]
    else:
        return ()
    dedup = [out[0]] + [p for a, p in zip(out, out[1:], strict=False) if math.dist(a, p) > 1e-9]
    return tuple(dedup) if len(dedup) >= 2 else ()
