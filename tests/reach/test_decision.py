"""Decision rule (paper eq. 13) and certificates."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from shapely.geometry import box

from shared.reach import (
    REPLAN,
    SAFE,
    STOP,
    Disc,
    certify,
    compile_corridor,
    compile_obstacles,
    decide,
    eta_cor,
    eta_int,
    eta_obs,
    reach_tube,
)


@pytest.mark.parametrize(("obs", "cor", "inter"), list(itertools.product([True, False], repeat=3)))
def test_decision_rule_truth_table(obs: bool, cor: bool, inter: bool) -> None:
    expected = STOP if (not obs or not inter) else (SAFE if cor else REPLAN)
    assert decide(obs, cor, inter) == expected


def _straight_tube():
    return reach_tube(
        [0, 0, 0],
        [[1.0, 0.0], [0.0, 0.0]],
        x_radius=[0.02] * 3,
        du=[0.05, 0.05],
        dt=0.1,
        steps=15,
        footprint=Disc(0.2),
    )


def test_certificate_names_the_failing_obstacle_and_step() -> None:
    tube = _straight_tube()
    obs = compile_obstacles([box(10, 10, 11, 11), box(1.0, -0.5, 1.2, 0.5)])
    cor = compile_corridor(box(-1, -1, 5, 1))
    certs = certify(eta_obs(tube, obs), eta_cor(tube, cor), eta_int(tube, []))
    moving, holding = certs
    assert moving.verdict == STOP and moving.reason == "obstacle_intersection"
    assert moving.failed_predicate == "obs" and moving.obstacle_index == 1
    v = moving.violations[0]
    assert v.step is not None
    # the robot front (0.2 m disc + uncertainty) reaches x = 1.0 after ~0.7 s
    assert (
        4 <= v.step <= 8
        and v.t0 == pytest.approx(0.1 * v.step)
        and v.t1 == pytest.approx(0.1 * v.step + 0.1)
    )
    assert holding.verdict == SAFE and holding.reason == "clear" and holding.violations == ()
    json.dumps([c.to_dict() for c in certs])


def test_corridor_exit_gives_replan_and_unknown_corridor_fails_closed() -> None:
    tube = _straight_tube()
    obs = compile_obstacles([])
    cor = compile_corridor(box(-1, -1, 1.0, 1))
    certs = certify(eta_obs(tube, obs), eta_cor(tube, cor), eta_int(tube, []))
    assert (
        certs[0].verdict == REPLAN
        and certs[0].reason == "corridor_exit"
        and certs[0].failed_predicate == "cor"
    )
    assert certs[1].verdict == SAFE
    unknown = certify(eta_obs(tube, obs), None, eta_int(tube, []))
    assert [c.verdict for c in unknown] == [REPLAN, REPLAN]
    assert all(c.reason == "no_corridor" for c in unknown)


def test_robot_intersection_is_stop_and_names_the_robot() -> None:
    tube = _straight_tube()
    other = reach_tube(
        [1.5, 0, np.pi],
        [0.0, 0.0],
        x_radius=[0.02] * 3,
        du=[0.0, 0.0],
        dt=0.1,
        steps=15,
        footprint=Disc(0.3),
    )
    certs = certify(eta_obs(tube, compile_obstacles([])), None, eta_int(tube, [("svea", other)]))
    assert (
        certs[0].verdict == STOP
        and certs[0].reason == "robot_intersection"
        and certs[0].robot_id == "svea"
    )
    assert certs[1].verdict == REPLAN  # holding still: no robot conflict, corridor unknown


def test_a_violation_against_a_set_held_for_ever_has_no_end_time_in_its_certificate():
    # Another robot standing in its final set for ever (t1 = inf inside the engine) must
    # reach the contracts as None: every number in a contract is finite (DESIGN rule 10).
    import numpy as np

    from shared.reach.decision import certify
    from shared.reach.predicates import PredicateResult

    def result(ok: bool, t1: float) -> PredicateResult:
        return PredicateResult(ok=np.array([ok]), violated=np.array([[not ok]]), step=np.array([0 if not ok else -1]),
                               index=np.array([-1]), t0=np.array([0.3]), t1=np.array([t1]),
                               robot_id=["svea" if not ok else None])

    (cert,) = certify(result(True, np.nan), result(True, np.nan), result(False, np.inf))
    (v,) = cert.violations
    assert v.predicate == "int" and v.t0 == 0.3 and v.t1 is None and v.robot_id == "svea"
    assert "inf" not in str(cert.to_dict())
