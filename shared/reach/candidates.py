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
* REPLAN: v = 0, ω = linspace(−½, ½, n)·ω_max (turn in place while a new plan comes).
* HOLD, STOP: the single candidate (0, 0).

:func:`select_best` picks the SAFE candidate whose nominal arc ends nearest to
the goal, plus 0.1 m per radian it would still have to turn to face it (without a
goal: the longest forward chord), ties broken by smaller
|ω| and then by the lower index, so the choice is deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array, positive_float, positive_int
from ._errors import ReachInputError
from .decision import SAFE, Certificate

__all__ = ["MODES", "generate_candidates", "nominal_endpoints", "select_best"]

FloatArray = NDArray[np.float64]

MODES = ("PROCEED", "AVOID_AND_PROCEED", "TURN_LEFT", "TURN_RIGHT", "REPLAN", "HOLD", "STOP")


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
    vc = min(vc, vmax)
    if mode in ("HOLD", "STOP"):
        return np.zeros((1, 2))
    if mode == "REPLAN":
        w = np.linspace(-0.5, 0.5, n) * wmax if n > 1 else np.zeros(1)
        return np.stack([np.zeros(n), w], axis=-1)
    fan = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    if mode == "PROCEED":
        v, spread, base = vc, 0.25, None
    elif mode == "AVOID_AND_PROCEED":
        v, spread, base = 0.6 * vc, 1.0, None
    else:
        v = 0.5 * vc
        side = 1.0 if mode == "TURN_LEFT" else -1.0
        base = side * (np.linspace(0.1, 1.0, n) if n > 1 else np.ones(1))
        spread = 0.0
    kmax = wmax / v
    if base is None:
        k0 = _goal_curvature(q, g, kmax)
        kappa = np.clip(k0 + spread * kmax * fan, -kmax, kmax)
    else:
        kappa = base * kmax
    u = np.stack([np.full(n, v), np.clip(v * kappa, -wmax, wmax)], axis=-1)
    if mode == "AVOID_AND_PROCEED" and turn_in_place and n >= 5:
        # A robot that can turn on the spot escapes a dead end by rotating: the two
        # outermost arcs of the fan become in-place turns at half the rate limit.
        u[0] = (0.0, -0.5 * wmax)
        u[-1] = (0.0, 0.5 * wmax)
    return u


def nominal_endpoints(state: FloatArray, inputs: FloatArray, horizon: float) -> FloatArray:
    """End points (B, 2) of the nominal arcs after ``horizon`` seconds (exact arc)."""
    v, w = inputs[:, 0], inputs[:, 1]
    thm = state[2] + 0.5 * w * horizon
    chord = v * horizon * np.sinc(w * horizon / (2.0 * np.pi))
    return np.asarray(state[:2] + np.stack([chord * np.cos(thm), chord * np.sin(thm)], axis=-1))


def select_best(
    inputs: ArrayLike,
    certificates: Sequence[Certificate],
    state: ArrayLike,
    goal: ArrayLike | None,
    *,
    horizon: float = 1.5,
) -> int | None:
    """Index of the best SAFE candidate, or None when none is SAFE.

    Best = nominal arc end nearest the goal (without goal: longest signed
    forward chord); ties (to 1e-9) → smaller |ω| → lower index.
    """
    u = as_float_array(inputs, "inputs", shape=(None, 2), min_ndim=2)
    if len(certificates) != u.shape[0]:
        raise ReachInputError(
            "certificates", f"{u.shape[0]} certificates (one per input)", len(certificates)
        )
    q = as_float_array(state, "state", shape=(3,), min_ndim=1).reshape(3)
    T = positive_float(horizon, "horizon")
    g = None if goal is None else as_float_array(goal, "goal", shape=(2,), min_ndim=1).reshape(2)
    return _select_best(u, certificates, q, g, T)


def _select_best(
    u: FloatArray,
    certificates: Sequence[Certificate],
    q: FloatArray,
    g: FloatArray | None,
    T: float,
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
    return min(safe, key=lambda i: (round(float(cost[i]), 9), round(abs(float(u[i, 1])), 9), i))


#: Metres of progress one radian of remaining heading error is worth in `select_best`.
HEADING_COST = 0.1
