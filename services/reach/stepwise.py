"""Per-band inflation of a scene's dynamic obstacles for one robot, compiled incrementally.

DESIGN rule 2, step by step: a pedestrian may have moved v_ped·(t − t_observed) by time
t, so band [a, b) of the tube (ending at now + b·Δt) gets that much on top of its other
inflation terms. Only that growth depends on `now`: the static members' O⁺ and the
dynamic members' footprints are the scene's. `StepwiseInflation` converts and compiles
the static part once per (scene, robot) and, each cycle, inflates and compiles only the
dynamic obstacles, then splices them back in scene order (`concat_obstacles`), so the
compiled bands are the same sets as compiling every member every cycle.
"""

from __future__ import annotations

from collections.abc import Sequence

from contracts import Obstacle, RobotConstraints
from shared.geometry.inflation import inflate_polygon
from shared.geometry.polygons import to_shapely
from shared.reach import CompiledObstacles, StepwiseObstacles, compile_obstacles, concat_obstacles


class StepwiseInflation:
    def __init__(self, members: Sequence[Obstacle], rc: RobotConstraints, *, pedestrian_speed: float,
                 dt: float, steps: int, bands: int) -> None:
        self.members = list(members)
        self.pedestrian_speed = pedestrian_speed
        self.dt = dt
        per = max(1, -(-steps // bands))
        self.bands = [(start, min(steps, start + per)) for start in range(0, steps, per)]
        # Each member's compiled static set, or (footprint, base radius) for a dynamic one.
        self._static: list[CompiledObstacles | None] = []
        self._dynamic: list[tuple[object, float, float]] = []
        for obs in self.members:
            if obs.dynamic:
                terms = rc.terms[obs.obstacle_id]
                self._static.append(None)
                self._dynamic.append((to_shapely(obs.footprint), terms.r_safe - terms.r_motion, obs.observed_at))
            else:
                self._static.append(compile_obstacles([to_shapely(rc.inflated[obs.obstacle_id])]))

    def at(self, now: float) -> StepwiseObstacles:
        """The bands of the tube starting at `now`."""
        out = []
        for start, stop in self.bands:
            t_end = now + stop * self.dt
            grown = iter([
                compile_obstacles([inflate_polygon(fp, base + self.pedestrian_speed * max(0.0, t_end - seen))])
                for fp, base, seen in self._dynamic
            ])
            parts = [s if s is not None else next(grown) for s in self._static]
            out.append((start, stop, concat_obstacles(parts)))
        return StepwiseObstacles(tuple(out))
