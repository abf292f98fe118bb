r"""The platform's stop manoeuvre and the per-step input intervals of a verified command.

DESIGN rule 8: a command is approved only if executing it until its expiry *and then*
the platform's stop manoeuvre down to standstill stays safe. A candidate's tube is
therefore built from one input interval per step (:mod:`.unicycle` accepts (B, N, 2)):

* execution phase, steps ``k < n_exec`` (until the command's latest possible expiry):
  hull(0, the candidate, the input the robot applies now, every command it may still be
  executing or about to receive) ± (δv, δω). With actuator lag the true input moves
  monotonically between these; 0 is in the hull because a HOLD, a STOP or an earlier
  expiry may start the stop manoeuvre at any time;
* stop phase, steps ``k >= n_exec``: the envelope of :class:`StopManoeuvre` from the
  execution hull's bounds down to standstill; the tube ends when every candidate of the
  batch is at standstill.

Platform model (what the integrator guarantees, from configuration): when the agent
begins its stop at t_s (it commands zero velocity at once), for s = t − t_s ≥ 0

    |v(t)| ≤ max(0, V − a·(s − τ)⁺) + δv,      |ω(t)| ≤ max(0, Ω − α·(s − τ)⁺) + δω

with V, Ω the bounds of |v|, |ω| of the actuator at t_s (the execution hull), a, α the
deceleration the platform guarantees after its actuator lag τ, and v = ω = 0 from
t_s + τ + max(V/a, Ω/α) on. A car-like platform (curvature limit κ) turns only while it
rolls: |ω| ≤ κ·|v|, so its yaw envelope is κ·(V_env + δv) + δω instead.

Stopping earlier than the latest expiry (a HOLD, an earlier expiry) is covered too: the
envelope is non-increasing after τ and 0 lies in the execution hull, so a stop that
starts earlier stays below the envelope of the latest one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import nonnegative, positive_float
from ._errors import ReachInputError
from ._lazy import lazy_module

# The compiled loops (numba), imported when a schedule is first built.
_kernels = lazy_module(f"{__package__}._kernels")

__all__ = ["StopManoeuvre", "input_schedule", "stop_steps"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StopManoeuvre:
    """Deceleration a (m/s²), yaw deceleration α (rad/s²) after an actuator lag τ (s)."""

    decel: float
    omega_decel: float
    lag: float

    def __post_init__(self) -> None:
        positive_float(self.decel, "decel")
        positive_float(self.omega_decel, "omega_decel")
        nonnegative(np.asarray(self.lag, np.float64), "lag")
        if not math.isfinite(float(self.lag)):
            raise ReachInputError("lag", "a finite number of seconds", self.lag)

    def duration(self, v_bound: float, omega_bound: float, *, car_like: bool = False) -> float:
        """Seconds from the start of the stop to standstill for |v| ≤ v_bound, |ω| ≤ omega_bound."""
        if car_like:
            return float(self.lag + abs(v_bound) / self.decel)
        return float(self.lag + max(abs(v_bound) / self.decel, abs(omega_bound) / self.omega_decel))

    def durations(self, bounds: FloatArray, *, car_like: bool = False) -> FloatArray:
        """:meth:`duration` of every row (|v|, |ω|) bound of `bounds` (B, 2), in one pass
        (the same operations on float64, so the same values)."""
        a = np.abs(bounds)
        t = a[:, 0] / self.decel
        if not car_like:
            t = np.maximum(t, a[:, 1] / self.omega_decel)
        return self.lag + t


def _hull(lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    return np.minimum(lo, 0.0), np.maximum(hi, 0.0)


def whole_steps(seconds: float, dt: float) -> int:
    """Steps of Δt that cover `seconds`, rounded up. A hair under the exact quotient still
    needs the full step (rounding must not end a tube before standstill, nor a commitment
    before its time); 1e-9 absorbs the float error of an exact multiple."""
    return int(math.ceil(seconds / dt - 1e-9))


def stop_steps(lo: ArrayLike, hi: ArrayLike, stop: StopManoeuvre, dt: float, *,
               car_like: bool = False) -> int:
    """Steps of Δt the stop phase needs for every candidate with execution hull [lo, hi] (B, 2)."""
    lo, hi = _hull(np.asarray(lo, np.float64), np.asarray(hi, np.float64))
    bound = np.maximum(-lo, hi)  # (B, 2)
    return whole_steps(float(stop.durations(bound, car_like=car_like).max()), dt)


def input_schedule(
    lo: FloatArray,
    hi: FloatArray,
    slack: tuple[float, float],
    n_exec: int,
    n_total: int,
    dt: float,
    stop: StopManoeuvre,
    *,
    max_curvature: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Per-step input centres and half-widths (B, n_total, 2) (see the module docstring).

    ``lo``/``hi`` (B, 2) bound the inputs the robot may apply while executing (0 is
    added here); ``slack`` = (δv, δω) the tracking uncertainty added to every interval.
    """
    # One compiled loop (shared/reach/_kernels.py): a cycle builds a schedule per robot
    # and committed command, each ~20 numpy calls on (B, n, 2) arrays otherwise.
    return _kernels.input_schedule(
        np.ascontiguousarray(lo, np.float64).reshape(-1, 2), np.ascontiguousarray(hi, np.float64).reshape(-1, 2),
        float(slack[0]), float(slack[1]), int(n_exec), int(n_total), float(dt), float(stop.lag), float(stop.decel),
        float(stop.omega_decel), max_curvature is not None,
        0.0 if max_curvature is None else float(max_curvature))
