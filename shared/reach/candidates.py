"""Arc-rollout candidate inputs and the choice among SAFE candidates.

A candidate is a constant input (v [m/s], ω [rad/s]) held over the horizon,
i.e. a circular arc of curvature κ = ω / v in the world frame.  The reasoner's
mode only shapes the candidate set; it never approves anything.

Choices per mode (n = ``n_candidates``, κ_max = ω_max / v, κ_goal = pure-pursuit
curvature 2 sin α / d towards the goal at bearing α and distance d, 0 without
a goal; all curvatures are clipped to ±κ_max):

* PROCEED: v = v_cruise, κ = κ_goal + linspace(−¼, ¼, n)·κ_max (narrow fan).
* AVOID_AND_PROCEED: v = 0.6·v_cruise, κ = κ_goal + linspace(−1, 1, n)·κ_max (wide fan);
  with ``turn_in_place`` the two outermost arcs are replaced by turns on the spot
  (v = 0, ω = ±½ω_max), so a robot boxed in by O⁺ can rotate out.
* TURN_LEFT / TURN_RIGHT: v = 0.5·v_cruise, κ = ±linspace(0.1, 1, n)·κ_max.
* CREEP: v = ¼·v_cruise, κ = κ_goal + linspace(−1, 1, n)·κ_max (the wide fan, slowly: a
  slower candidate has a shorter arc and a shorter stop, so its tube is smaller and a
  narrow gap that the faster fans cannot prove may still have a provable option); with
  ``turn_in_place`` its outermost arcs become turns on the spot, as in AVOID_AND_PROCEED.
* YIELD (give way to another robot, issue 12; a fixed set of 11, `n` is not used):
  (0, 0) wait; reverse at v = −½·v_cruise with ω ∈ {0, ±½ω_max, ±ω_max} and straight at
  v = −¼·v_cruise; forward sidesteps at v = ¼·v_cruise, ω = ±ω_max; and, with
  ``turn_in_place``, turns on the spot at
  ±½ω_max (otherwise forward arcs at ¼·v_cruise, ω = ±½ω_max). A car-like platform's
  arcs are clipped to its curvature limit by the caller, like every mode's.
  :func:`select_yield` chooses among the SAFE ones.
* REPLAN: v = 0, ω = linspace(−½, ½, n)·ω_max (turn in place while a new plan comes).
* HOLD, STOP: the single candidate (0, 0).

:func:`select_best` picks the SAFE candidate whose nominal arc ends nearest to
the goal, plus 0.1 m per radian it would still have to turn to face it (without a
goal: the longest forward chord), ties broken by smaller
|ω| and then by the lower index, so the choice is deterministic.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array, positive_float, positive_int
from ._errors import ReachInputError
from ._lazy import lazy_module
from .decision import SAFE, Certificate

# The compiled loops (numba), imported when a ranking first runs.
_kernels = lazy_module(f"{__package__}._kernels")

__all__ = ["MODES", "generate_candidates", "nominal_endpoints", "select_best", "select_yield"]

FloatArray = NDArray[np.float64]

MODES = ("PROCEED", "AVOID_AND_PROCEED", "CREEP", "YIELD", "TURN_LEFT", "TURN_RIGHT", "REPLAN", "HOLD", "STOP")


def _goal_curvature(state: FloatArray, goal: FloatArray | None, kmax: float) -> float:
    if goal is None:
        return 0.0
    d = goal - state[:2]
    dist = float(np.hypot(d[0], d[1]))
    if dist < 1e-9:
        return 0.0
    alpha = float(np.arctan2(d[1], d[0]) - state[2])
    alpha = (alpha + np.pi) % (2.0 * np.pi) - np.pi
    if abs(alpha) > np.pi / 2:  # goal behind: turn as hard as allowed towards it
        return float(np.sign(alpha) * kmax)
    return float(np.clip(2.0 * np.sin(alpha) / dist, -kmax, kmax))


def generate_candidates(
    state: ArrayLike,
    mode: str,
    *,
    v_max: float,
    omega_max: float,
    v_cruise: float,
    goal: ArrayLike | None = None,
    n_candidates: int = 9,
    turn_in_place: bool = False,
) -> FloatArray:
    """Candidate inputs (B, 2) for ``mode`` (see module docstring for the choices)."""
    q = as_float_array(state, "state", shape=(3,), min_ndim=1)
    if q.ndim != 1:
        raise ReachInputError("state", "shape (3,)", f"shape {q.shape}")
    if mode not in MODES:
        raise ReachInputError("mode", f"one of {', '.join(MODES)}", repr(mode))
    vmax = positive_float(v_max, "v_max")
    wmax = positive_float(omega_max, "omega_max")
    vc = positive_float(v_cruise, "v_cruise")
    n = positive_int(n_candidates, "n_candidates")
    g = None if goal is None else as_float_array(goal, "goal", shape=(2,), min_ndim=1).reshape(2)
    return generate_candidates_unchecked(q, mode, vmax, wmax, vc, g, n, turn_in_place)


def generate_candidates_unchecked(
    q: FloatArray,
    mode: str,
    vmax: float,
    wmax: float,
    vc: float,
    g: FloatArray | None,
    n: int,
    turn_in_place: bool,
) -> FloatArray:
    """Kernel of :func:`generate_candidates` (validated inputs: state (3,), a mode of
    MODES, positive finite floats, goal (2,) or None, n ≥ 1). For the gate's own requests,
    whose state, goal and mode `gate._check_request` and whose limits the spec and the
    config already checked."""
    vc = min(vc, vmax)
    if mode in ("HOLD", "STOP"):
        return np.zeros((1, 2))
    if mode == "REPLAN":
        w = _fan(-0.5, 0.5, n, 0.0) * wmax
        return np.stack([np.zeros(n), w], axis=-1)
    if mode == "YIELD":
        return _yield_candidates(vc, wmax, turn_in_place)
    fan = _fan(-1.0, 1.0, n, 0.0)
    if mode == "PROCEED":
        v, spread, base = vc, 0.25, None
    elif mode == "AVOID_AND_PROCEED":
        v, spread, base = 0.6 * vc, 1.0, None
    elif mode == "CREEP":
        v, spread, base = 0.25 * vc, 1.0, None
    else:
        v = 0.5 * vc
        side = 1.0 if mode == "TURN_LEFT" else -1.0
        base = side * _fan(0.1, 1.0, n, 1.0)
        spread = 0.0
    kmax = wmax / v
    if base is None:
        k0 = _goal_curvature(q, g, kmax)
        kappa = np.clip(k0 + spread * kmax * fan, -kmax, kmax)
    else:
        kappa = base * kmax
    u = np.stack([np.full(n, v), np.clip(v * kappa, -wmax, wmax)], axis=-1)
    if mode in ("AVOID_AND_PROCEED", "CREEP") and turn_in_place and n >= 5:
        # A robot that can turn on the spot escapes a dead end by rotating: the two
        # outermost arcs of the fan become in-place turns at half the rate limit.
        u[0] = (0.0, -0.5 * wmax)
        u[-1] = (0.0, 0.5 * wmax)
    return u


@functools.lru_cache(maxsize=32)
def _fan(lo: float, hi: float, n: int, single: float) -> FloatArray:
    """linspace(lo, hi, n), or [single] for n = 1: the fan offsets of a mode, the same
    few for every robot and cycle, so computed once each. Read-only (shared by every
    caller; each result is a new array computed from it)."""
    fan = np.linspace(lo, hi, n) if n > 1 else np.full(1, single)
    fan.flags.writeable = False
    return fan


def _yield_candidates(vc: float, wmax: float, turn_in_place: bool) -> FloatArray:
    back, side = -0.5 * vc, 0.25 * vc
    rows = [(0.0, 0.0)]
    rows += [(back, f * wmax) for f in (0.0, 0.5, -0.5, 1.0, -1.0)]
    rows += [(-side, 0.0)]  # slowly back: a shorter stop, so it still fits close to a wall
    rows += [(side, wmax), (side, -wmax)]
    rows += [(0.0, 0.5 * wmax), (0.0, -0.5 * wmax)] if turn_in_place else [(side, 0.5 * wmax), (side, -0.5 * wmax)]
    return np.array(rows, dtype=np.float64)


def nominal_endpoints(state: FloatArray, inputs: FloatArray, horizon: float) -> FloatArray:
    """End points (B, 2) of the nominal arcs after ``horizon`` seconds (exact arc)."""
    # One compiled loop (shared/reach/_kernels.py): the ranking calls this for every
    # robot's candidates, several times a cycle.
    return _kernels.nominal_endpoints(np.ascontiguousarray(state, np.float64).reshape(3),
                                      np.ascontiguousarray(inputs, np.float64).reshape(-1, 2), float(horizon))


def _ranking_args(
    inputs: ArrayLike, certificates: Sequence[Certificate], state: ArrayLike, horizon: float
) -> tuple[FloatArray, FloatArray, float]:
    """Checked arguments of a ranking (`select_best`, `select_yield`): inputs (B, 2), one
    certificate per input, state (3,), horizon > 0."""
    u = as_float_array(inputs, "inputs", shape=(None, 2), min_ndim=2)
    if len(certificates) != u.shape[0]:
        raise ReachInputError(
            "certificates", f"{u.shape[0]} certificates (one per input)", len(certificates)
        )
    q = as_float_array(state, "state", shape=(3,), min_ndim=1).reshape(3)
    return u, q, positive_float(horizon, "horizon")


def select_best(
    inputs: ArrayLike,
    certificates: Sequence[Certificate],
    state: ArrayLike,
    goal: ArrayLike | None,
    *,
    horizon: float = 1.5,
    penalty: ArrayLike | None = None,
) -> int | None:
    """Index of the best SAFE candidate, or None when none is SAFE.

    Best = nominal arc end nearest the goal (without goal: longest signed
    forward chord), plus `penalty` (B,) metres per candidate when given; ties (to
    1e-9) → smaller |ω| → lower index.
    """
    u, q, T = _ranking_args(inputs, certificates, state, horizon)
    g = None if goal is None else as_float_array(goal, "goal", shape=(2,), min_ndim=1).reshape(2)
    extra = None if penalty is None else as_float_array(penalty, "penalty", shape=(u.shape[0],), min_ndim=1)
    return select_best_unchecked(u, certificates, q, g, T, extra)


def select_best_unchecked(
    u: FloatArray,
    certificates: Sequence[Certificate],
    q: FloatArray,
    g: FloatArray | None,
    T: float,
    penalty: FloatArray | None = None,
) -> int | None:
    """Kernel of :func:`select_best` (validated inputs)."""
    safe = [i for i, c in enumerate(certificates) if c.verdict == SAFE]
    if not safe:
        return None
    ends = nominal_endpoints(q, u, T)
    if g is None:
        cost = -((ends - q[:2]) @ np.array([np.cos(q[2]), np.sin(q[2])]))
    else:
        # Distance left to the goal, plus HEADING_COST per radian the robot would still
        # have to turn to face it: among turns on the spot, the one toward the goal wins.
        d = g - ends
        bearing = np.arctan2(d[:, 1], d[:, 0])
        heading = q[2] + u[:, 1] * T
        off = np.abs((bearing - heading + np.pi) % (2.0 * np.pi) - np.pi)
        cost = np.hypot(d[:, 0], d[:, 1]) + HEADING_COST * off
    if penalty is not None:
        cost = cost + penalty
    costs, omegas = cost.tolist(), u[:, 1].tolist()
    # Only candidates within 2e-9 of the cheapest can tie with it after rounding to 1e-9
    # (round moves a value by at most 0.5e-9 and never reorders two): the exact key is
    # taken over those, so the choice is the one over every SAFE candidate.
    cheapest = min(costs[i] for i in safe)
    near = [i for i in safe if costs[i] <= cheapest + 2e-9] or safe
    return min(near, key=lambda i: (round(costs[i], 9), round(abs(omegas[i]), 9), i))


#: Metres of progress one radian of remaining heading error is worth in `select_best`.
HEADING_COST = 0.1
#: `select_yield`: weight of the distance from the other robot (backing away from it
#: when no move gets further off its way), and the least gain (m) worth moving for.
YIELD_AWAY_WEIGHT = 0.25
YIELD_MIN_GAIN_M = 0.02
#: `select_yield`: metres a wait on the left of the other's way is worth.
YIELD_LEFT_BONUS = 0.15


def _polyline_distance(points: FloatArray, line: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Distances (B,) from points (B, 2) to a polyline (K, 2), K ≥ 1, and on which side
    of its nearest segment each point lies (+1 left, −1 right, 0 on it or K = 1)."""
    if line.shape[0] == 1:
        return np.asarray(np.hypot(*(points - line[0]).T)), np.zeros(points.shape[0])
    a, b = line[:-1], line[1:]
    ab = b - a  # (S, 2)
    L2 = np.maximum(np.einsum("sd,sd->s", ab, ab), 1e-18)
    ap = points[:, None, :] - a[None]  # (B, S, 2)
    t = np.clip(np.einsum("bsd,sd->bs", ap, ab) / L2, 0.0, 1.0)
    near = a[None] + t[..., None] * ab[None]
    d = np.hypot(*(points[:, None, :] - near).transpose(2, 0, 1))
    k = np.argmin(d, axis=1)
    rows = np.arange(points.shape[0])
    cross = ab[k, 0] * ap[rows, k, 1] - ab[k, 1] * ap[rows, k, 0]
    return np.asarray(d[rows, k]), np.sign(cross)


def select_yield(
    inputs: ArrayLike,
    certificates: Sequence[Certificate],
    state: ArrayLike,
    ways: Sequence[ArrayLike],
    clear_m: float,
    *,
    horizon: float = 1.5,
) -> int | None:
    """Index of the SAFE candidate that best gives way, or None when none is SAFE.

    `ways` are the ways ahead of the robots this one yields to, each a polyline (K, 2)
    from that robot's position to where its way ends (its goal, or the look-ahead). With e
    the candidate's nominal arc end (the robot's position for waiting), d_way the distance
    from e to the nearest way and d_pos to the nearest end of one (where such a robot is
    now, or where it will stop: backing off toward it would park in its way):

        score = min(clear_m, d_way) + YIELD_AWAY_WEIGHT · min(2·clear_m, d_pos)
            + YIELD_LEFT_BONUS · [e lies left of that way]

(the passing robot keeps the yielding one on its left, so the two pick opposite sides:
services/reach/decide.py `detour_target`).

    Waiting (a (0, 0) candidate) wins when it is SAFE and already clear_m off every way,
    or when no candidate scores YIELD_MIN_GAIN_M more than it: a robot that has given way
    stays put instead of creeping further. Otherwise the highest score; ties (to 1e-9) →
    smaller |v| → smaller |ω| → lower index. Pure ranking: it only picks among candidates
    the predicates already found SAFE.
    """
    u, q, T = _ranking_args(inputs, certificates, state, horizon)
    clear = positive_float(clear_m, "clear_m")
    lines = [as_float_array(w, f"ways[{i}]", shape=(None, 2), min_ndim=2) for i, w in enumerate(ways)]
    safe = [i for i, c in enumerate(certificates) if c.verdict == SAFE]
    if not safe:
        return None
    if not lines:
        waits = [i for i in safe if not u[i].any()]
        return waits[0] if waits else None
    ends = nominal_endpoints(q, u, T)
    dist_side = [_polyline_distance(ends, w) for w in lines]
    d_all = np.array([d for d, _ in dist_side])
    nearest = np.argmin(d_all, axis=0)
    d_way = d_all[nearest, np.arange(len(ends))]
    left = np.array([s for _, s in dist_side])[nearest, np.arange(len(ends))] > 0
    d_pos = np.min([np.hypot(*(ends - w[k]).T) for w in lines for k in (0, -1)], axis=0)
    score = (np.minimum(clear, d_way) + YIELD_AWAY_WEIGHT * np.minimum(2.0 * clear, d_pos)
             + YIELD_LEFT_BONUS * left)
    best = max(safe, key=lambda i: (round(float(score[i]), 9), -round(abs(float(u[i, 0])), 9),
                                    -round(abs(float(u[i, 1])), 9), -i))
    waits = [i for i in safe if not u[i].any()]
    if waits:
        w = waits[0]
        if d_way[w] >= clear or score[best] < score[w] + YIELD_MIN_GAIN_M:
            return w
    return best
