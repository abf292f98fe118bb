"""The reach service's incremental compilation gives the same sets as compiling anew.

`concat_obstacles` and `StepwiseInflation` exist for speed only (compile static
obstacles once per scene, re-inflate only pedestrians each cycle): these tests pin them
to the direct computation they replace, array for array.
"""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from services.reach.bench import bench_scene
from services.reach.stepwise import StepwiseInflation
from shared.geometry.inflation import inflate_polygon
from shared.geometry.polygons import to_shapely
from shared.reach import CompiledObstacles, ReachInputError, compile_obstacles, concat_obstacles


def _same(a: CompiledObstacles, b: CompiledObstacles) -> None:
    assert a.count == b.count
    np.testing.assert_array_equal(a.lo, b.lo)
    np.testing.assert_array_equal(a.hi, b.hi)
    np.testing.assert_array_equal(a.seg_start, b.seg_start)
    for f in ("mid", "half", "normal", "lo", "hi", "a", "b", "owner"):
        np.testing.assert_array_equal(getattr(a.seg, f), getattr(b.seg, f))


def test_concatenated_obstacles_equal_one_compilation():
    polys = [box(0, 0, 1, 1), Polygon([(2, 0), (3, 0), (2.5, 1)]), box(4, 4, 6, 6).difference(box(4.5, 4.5, 5, 5)),
             box(-3, -1, -2, 2)]
    whole = compile_obstacles(polys)
    _same(concat_obstacles([compile_obstacles([p]) for p in polys]), whole)
    _same(concat_obstacles([compile_obstacles(polys[:2]), compile_obstacles([]), compile_obstacles(polys[2:])]), whole)
    assert concat_obstacles([]).count == 0
    with pytest.raises(ReachInputError, match="parts"):
        concat_obstacles(whole)  # type: ignore[arg-type]


def test_stepwise_inflation_equals_inflating_every_member_every_cycle():
    scene, _, t_scene = bench_scene(2, dynamic=True)
    assert any(o.dynamic for o in scene.obstacles)
    speed, dt, steps, bands = 1.5, 0.1, 15, 5
    per = -(-steps // bands)
    for rc in scene.robots.values():
        members = [o for o in scene.obstacles if o.obstacle_id in rc.inflated]
        inc = StepwiseInflation(members, rc, pedestrian_speed=speed, dt=dt, band_steps=per)
        for now, n, shift in ((t_scene + 0.05, steps, 0.0), (t_scene + 0.4, 12, 0.02)):
            got = inc.at(now, n, shift)
            for (start, stop, obs), k in zip(got.bands, range(0, n, per), strict=True):
                assert (start, stop) == (k, min(n, k + per))
                t_end = now + stop * dt
                polys = []
                for o in members:
                    if o.dynamic:
                        terms = rc.terms[o.obstacle_id]
                        r = terms.r_safe - terms.r_motion + speed * (t_end - (o.observed_at - shift))
                        polys.append(inflate_polygon(to_shapely(o.footprint), r))
                    else:
                        polys.append(to_shapely(rc.inflated[o.obstacle_id]))
                _same(obs, compile_obstacles(polys))
        with pytest.raises(ValueError, match="clock_offset"):
            inc.at(t_scene - 10.0, steps)  # observed after the tube's steps: refused, never clipped


def test_far_tubes_skipped_by_the_box_prefilter_keep_the_verdict_and_the_index():
    from shared.reach import ReachConfig, eta_int, reach_tube

    def tube(x: float, y: float, v: float = 0.4) -> object:
        return reach_tube([x, y, 0.0], [[v, 0.0]], x_radius=[0.05, 0.05, 0.02], du=[0.05, 0.05],
                          dt=ReachConfig().dt, steps=ReachConfig().steps)

    me = tube(0.0, 0.0)
    near = tube(0.3, 0.0, 0.0)  # in the way
    far = [("far1", tube(50.0, 50.0)), ("far2", tube(-40.0, 3.0))]
    alone = eta_int(me, [("near", near)])
    mixed = eta_int(me, [*far, ("near", near), ("far3", tube(0.0, 30.0))])
    assert not alone.ok.any() and not mixed.ok.any()
    np.testing.assert_array_equal(alone.step, mixed.step)
    assert list(mixed.index) == [2] and mixed.robot_id == ("near",)
    assert eta_int(me, far).ok.all()
