"""One team cycle: tubes computed once and batched give exactly the per-robot results.

The reach service computes every robot's committed tube and candidate tubes once per
cycle, in as few batches as their schedules allow (issue 16), instead of one tube per
robot pair. Batching must change no set and no decision: these tests compare the
batched path with the one-robot-at-a-time functions, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from shared.reach import (
    Disc,
    PlannedCandidates,
    ReachConfig,
    ReachInputError,
    Rectangle,
    RobotReachSpec,
    StopManoeuvre,
    committed_tube,
    committed_tubes,
    compile_corridor,
    compile_obstacles,
    evaluate_candidates,
    plan_candidates,
    verify_robot,
)

STOP_GO2 = StopManoeuvre(decel=1.5, omega_decel=3.0, lag=0.1)
STOP_SVEA = StopManoeuvre(decel=0.8, omega_decel=2.0, lag=0.15)
CFG = ReachConfig(dt=0.1, steps=15, sets_in_centre_space=True)
ROOM = compile_corridor(box(-2, -4, 9, 4).difference(box(3.0, 2.0, 3.5, 2.5)))
OBS = compile_obstacles([box(2.0, -0.4, 2.5, 0.2), box(4.0, 1.0, 4.6, 1.6)])


def _spec(rid: str, *, svea: bool = False, current=(0.3, 0.1), executing=((0.4, 0.0),)) -> RobotReachSpec:
    return RobotReachSpec(robot_id=rid, footprint=Rectangle(0.6, 0.35) if svea else Disc(0.35),
                          v_max=1.0, omega_max=1.0, v_cruise=0.5, dv=0.05, domega=0.1,
                          x_radius=(0.05, 0.05, 0.03), max_curvature=1.5 if svea else None,
                          current_input=current, stop=STOP_SVEA if svea else STOP_GO2, executing=executing)


TEAM = [
    ((0.0, 0.0, 0.0), _spec("go2"), "PROCEED", (6.0, 0.0)),
    ((0.0, 2.0, -0.3), _spec("svea", svea=True), "AVOID_AND_PROCEED", (6.0, 1.0)),
    ((1.0, -2.0, 0.5), _spec("r2"), "PROCEED", (6.0, -1.0)),
    ((-1.0, 1.0, 0.2), _spec("r3", current=(0.0, 0.0), executing=()), "AVOID_AND_PROCEED", (5.0, 3.0)),
]


def _same_tube(a, b) -> None:
    for name in ("t0", "t1", "centers", "generators", "pos_centers", "pos_generators", "inputs", "point_generators"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.exec_steps == b.exec_steps


def test_batched_candidates_give_verify_robots_results_bit_for_bit() -> None:
    others = [("x", committed_tube((3.0, 0.5, np.pi), _spec("x"), [(0.3, 0.0)], 10.8, CFG, t_start=10.0))]
    planned = plan_candidates(TEAM, CFG, t_now=10.0)
    assert [p.robot_id for p in planned] == ["go2", "svea", "r2", "r3"]
    for req, p in zip(TEAM, planned, strict=True):
        alone = verify_robot(*req, OBS, ROOM, others, CFG, t_now=10.0)
        batched = evaluate_candidates(p, OBS, ROOM, others, CFG)
        assert batched.decision == alone.decision and batched.reason == alone.reason
        assert batched.chosen_input == alone.chosen_input
        assert [c.to_dict() for c in batched.certificates] == [c.to_dict() for c in alone.certificates]
        _same_tube(batched.tube, alone.tube)
    # The two go2-like robots share one batch; the car (another stop) gets its own.
    assert planned[0].tubes.n_steps == planned[2].tubes.n_steps


def test_batched_committed_tubes_are_each_robots_own() -> None:
    items = [((0.0, 0.0, 0.0), _spec("go2"), [(0.4, 0.0), (0.2, 0.3)], 10.7),
             ((0.0, 2.0, -0.3), _spec("svea", svea=True), [(0.5, 0.2)], 10.9),
             ((1.0, -2.0, 0.5), _spec("r2"), [], 10.0),
             ((2.0, -2.0, 0.5), _spec("r3"), [(0.3, 0.0)], 10.7),
             # the same execution phase as go2 and r3, a longer stop: its own batch
             ((3.0, 2.0, 0.0), _spec("r4", svea=True), [(0.4, 0.0)], 10.7)]
    batch = committed_tubes(items, CFG, t_start=10.0, min_steps=15)
    for item, tube in zip(items, batch, strict=True):
        _same_tube(tube, committed_tube(*item, CFG, t_start=10.0, min_steps=15))
        assert tube.t1[-1] == np.inf  # at standstill for ever after


def test_bad_requests_name_the_argument() -> None:
    with pytest.raises(ReachInputError, match="requests"):
        plan_candidates([("not a request",)], CFG, t_now=0.0)  # type: ignore[list-item]
    with pytest.raises(ReachInputError, match="t_now"):
        plan_candidates(TEAM[:1], CFG, t_now=float("nan"))
    with pytest.raises(ReachInputError, match="planned"):
        evaluate_candidates("x", OBS, ROOM, [], CFG)  # type: ignore[arg-type]
    assert isinstance(plan_candidates(TEAM[:1], CFG, t_now=0.0)[0], PlannedCandidates)
