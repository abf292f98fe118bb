"""Gate options the reach service relies on: centre-point constraints, actuator lag,
curvature limits."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon, box

from shared.reach import (
    Disc,
    ReachConfig,
    RobotReachSpec,
    compile_corridor,
    compile_obstacles,
    contains_points,
    verify_robot,
)
from shared.reach.zonotope import Zonotope
from tests.reach._sim import simulate


def _spec(**kw) -> RobotReachSpec:
    base = dict(robot_id="svea", footprint=Disc(0.35), v_max=1.0, omega_max=1.0, v_cruise=0.4,
                dv=0.05, domega=0.05, x_radius=(0.01, 0.01, 0.005))
    base.update(kw)
    return RobotReachSpec(**base)


ROOM = compile_corridor(box(-5, -5, 10, 5))


def test_centre_space_sets_do_not_count_the_footprint_twice():
    # An obstacle whose boundary is 0.25 m from the straight path: a body of radius 0.35
    # would touch it, but O⁺ in centre-point space already includes r_robot.
    obs = compile_obstacles([Polygon([(0.5, 0.25), (1.5, 0.25), (1.5, 1.0), (0.5, 1.0)])])
    body = verify_robot((0, 0, 0), _spec(), "PROCEED", (5.0, 0.0), obs, ROOM, [], ReachConfig())
    centre = verify_robot((0, 0, 0), _spec(), "PROCEED", (5.0, 0.0), obs, ROOM, [],
                          ReachConfig(sets_in_centre_space=True))
    straight = int(np.argmin(np.abs(body.inputs[:, 1])))
    assert body.verdicts[straight] == "STOP"
    assert centre.verdicts[straight] == "SAFE"


def test_tube_of_a_lagging_actuator_contains_the_true_motion():
    # The robot drives at (0.1, 0.4) now; the new command (0.4, 0) is tracked with a
    # first-order lag (τ = 0.18 s), as the SVEA does. The hull input set must contain it.
    spec = _spec(current_input=(0.1, 0.4), x_radius=(0.0, 0.0, 0.0), disturbance=(0.0, 0.0, 0.0),
                 dv=0.0, domega=0.0)
    res = verify_robot((0, 0, 0), spec, "PROCEED", (5.0, 0.0), compile_obstacles([]), ROOM, [],
                       ReachConfig(sets_in_centre_space=True))
    i = res.chosen_index
    assert i is not None
    cmd = res.inputs[i]
    tube = res.candidate_tubes.candidate(i)
    h, sub = 0.1 / 50, 50
    K = 15 * sub
    t = np.arange(K) * h
    alpha = np.exp(-t / 0.18)
    v = cmd[0] + (0.1 - cmd[0]) * alpha
    om = cmd[1] + (0.4 - cmd[1]) * alpha
    states = simulate(np.zeros((1, 3)), v[None], om[None], np.zeros((1, K, 3)), h)[0]
    for k in range(15):
        pts = states[k * sub:(k + 1) * sub + 1, :2]
        z = Zonotope(tube.pos_centers[0, k], tube.pos_generators[0, k])
        assert contains_points(z, pts, tol=1e-9).all(), k
    # Without the hull, the same motion escapes: the option is what makes it sound.
    plain = verify_robot((0, 0, 0), _spec(x_radius=(0, 0, 0), disturbance=(0, 0, 0), dv=0, domega=0),
                         "PROCEED", (5.0, 0.0), compile_obstacles([]), ROOM, [],
                         ReachConfig(sets_in_centre_space=True))
    j = int(np.argmin(np.abs(plain.inputs[:, 1] - cmd[1])))
    pt = plain.candidate_tubes.candidate(j)
    escaped = any(
        not contains_points(Zonotope(pt.pos_centers[0, k], pt.pos_generators[0, k]),
                            states[(k + 1) * sub, :2][None], tol=1e-9).all()
        for k in range(15)
    )
    assert escaped


def test_candidates_respect_the_platform_curvature_limit():
    res = verify_robot((0, 0, 0), _spec(max_curvature=0.5), "AVOID_AND_PROCEED", (0.0, 4.0),
                       compile_obstacles([]), ROOM, [], ReachConfig())
    v, w = res.inputs[:, 0], res.inputs[:, 1]
    assert np.all(np.abs(w) <= 0.5 * np.abs(v) + 1e-12)
    assert np.any(np.abs(w) > 0)


def test_stepwise_obstacles_test_each_step_against_its_own_band():
    from shared.reach import StepwiseObstacles, eta_obs, reach_tube

    tube = reach_tube((0, 0, 0), [[0.4, 0.0]], x_radius=(0.01, 0.01, 0.005), du=(0.05, 0.05),
                      dt=0.1, steps=15, footprint=Disc(0.3))
    ahead = lambda r: compile_obstacles([box(0.9 - r, -0.2 - r, 1.2 + r, 0.2 + r)])  # noqa: E731
    one = eta_obs(tube, ahead(0.0))
    same = eta_obs(tube, StepwiseObstacles(((0, 15, ahead(0.0)),)))
    assert (one.ok == same.ok).all() and (one.step == same.step).all()
    # A person-sized set ahead that only grows late: early steps see the small one.
    grow = StepwiseObstacles(((0, 5, ahead(0.0)), (5, 10, ahead(0.1)), (10, 15, ahead(0.4))))
    r = eta_obs(tube, grow)
    big = eta_obs(tube, ahead(0.4))
    assert not r.ok[0] and r.step[0] >= big.step[0]
    assert r.violated[0, :5].sum() <= big.violated[0, :5].sum()
