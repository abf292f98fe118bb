"""Per-band inflation of a scene's dynamic obstacles for one robot, compiled incrementally.

DESIGN rule 2, step by step: a pedestrian may have moved v_ped·(t − t_observed) by time
t, so band [a, b) of the tube (ending at now + b·Δt) gets that much on top of its other
inflation terms. The bands cover `n` steps, the whole tube up to standstill. t_observed
is the frame's stamp on the camera robot's clock, mapped to its earliest server time with
`scene_shift` (the upper bound of that clock's offset); a negative age is refused, never
clipped.

A tracked person (issue 12: velocity and its error bound in the scene, under the
acceleration bound `accel`) gets the tighter set-based prediction of
`shared.geometry.tracking.predicted_over` instead: the untracked disc intersected with the
footprint moved by v̂·τ and grown by δ·τ + a·τ²/2 (both contain the person), over every
age of the band: from its first step's start at the camera clock's smallest offset to
its last step's end at the largest. (The tracked set moves while it grows: a set for the
band's end age alone left the person's earlier positions outside, red-team finding.)

Only that growth depends on `now`: the static members' O⁺ and the dynamic members'
footprints are the scene's. `StepwiseInflation` converts and compiles the static part
once per (scene, robot) and, each cycle, inflates and compiles only the dynamic
obstacles, then splices them back in scene order (`concat_obstacles`), so the compiled
bands are the same sets as compiling every member every cycle.
"""

from __future__ import annotations

from collections.abc import Sequence

from contracts import Obstacle, RobotConstraints
from shared.geometry.polygons import to_shapely
from shared.geometry.tracking import predicted_over
from shared.limits import at_least
from shared.reach import CompiledObstacles, StepwiseObstacles, compile_obstacles, concat_obstacles


class StepwiseInflation:
    def __init__(self, members: Sequence[Obstacle], rc: RobotConstraints, *, pedestrian_speed: float,
                 dt: float, band_steps: int, accel: float | None = None) -> None:
        self.pedestrian_speed = pedestrian_speed
        self.accel = accel
        self.dt = dt
        self.per = max(1, int(band_steps))
        # Each member's compiled static set, or None for a dynamic one (grown per cycle).
        self._static: list[CompiledObstacles | None] = []
        self._dynamic: list[tuple[str, object, float, float, Obstacle]] = []
        for obs in members:
            if obs.dynamic:
                terms = rc.terms[obs.obstacle_id]
                self._static.append(None)
                self._dynamic.append((obs.obstacle_id, to_shapely(obs.footprint), terms.r_safe - terms.r_motion,
                                      obs.observed_at, obs))
            else:
                self._static.append(compile_obstacles([to_shapely(rc.inflated[obs.obstacle_id])]))

    def at(self, now: float, n: int, scene_shift: float = 0.0, scene_shift_low: float | None = None) -> StepwiseObstacles:
        """The bands of an `n`-step tube starting at `now`. `scene_shift`/`scene_shift_low`:
        the bounds of the camera clock's offset (low = high when it is known exactly)."""
        low = scene_shift if scene_shift_low is None else scene_shift_low
        out = []
        for start in range(0, n, self.per):
            stop = min(n, start + self.per)
            t_start, t_end = now + start * self.dt, now + stop * self.dt
            grown = []
            for oid, footprint, base, seen, obs in self._dynamic:
                age = t_end - (seen - scene_shift)
                if not at_least(age, 0.0):
                    raise ValueError(f"clock_offset: obstacle {oid} observed after the tube's step")
                tracked = obs.velocity is not None and obs.velocity_error_mps is not None and self.accel is not None
                grown.append(compile_obstacles([predicted_over(
                    footprint, base, t_start - (seen - low), age, v_ped=self.pedestrian_speed,
                    velocity=obs.velocity if tracked else None, error_mps=obs.velocity_error_mps if tracked else None,
                    accel=self.accel if tracked else None)]))
            it = iter(grown)
            parts = [s if s is not None else next(it) for s in self._static]
            out.append((start, stop, concat_obstacles(parts)))
        return StepwiseObstacles(tuple(out))
