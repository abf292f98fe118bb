"""Gate facade: per-robot verification, candidate generation and selection."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _sim import random_signals, simulate
from shapely.geometry import box

from shared.reach import (
    MODES,
    Disc,
    ReachConfig,
    ReachInputError,
    Rectangle,
    RobotReachSpec,
    Zonotope,
    compile_corridor,
    compile_obstacles,
    contains_points,
    evaluate_candidates,
    generate_candidates,
    other_robot_tube,
    plan_candidates,
    select_best,
    verify_robot,
)

GO2 = RobotReachSpec(
    robot_id="go2",
    footprint=Disc(0.35),
    v_max=1.0,
    omega_max=1.2,
    v_cruise=0.6,
    dv=0.05,
    domega=0.1,
    x_radius=(0.05, 0.05, 0.03),
)
SVEA = RobotReachSpec(
    robot_id="svea",
    footprint=Rectangle(0.6, 0.35),
    v_max=1.2,
    omega_max=1.0,
    v_cruise=0.8,
    dv=0.05,
    domega=0.1,
    x_radius=(0.05, 0.05, 0.03),
)
CFG = ReachConfig()
ROOM = compile_corridor(box(-1, -3, 8, 3).difference(box(3.0, 2.0, 3.5, 2.5)))


def test_clear_room_gives_safe_with_the_candidate_heading_to_the_goal() -> None:
    res = verify_robot([0, 0, 0], GO2, "PROCEED", (5.0, 0.0), compile_obstacles([]), ROOM, [], CFG)
    assert res.decision == "SAFE" and res.reason == "clear"
    assert res.chosen_index == 4 and res.chosen_input == pytest.approx((0.6, 0.0))
    assert len(res.certificates) == 9 and res.tube.n_candidates == 1
    json.dumps(res.to_dict())


def test_obstacle_ahead_stops_proceed_but_slower_avoid_candidates_pass() -> None:
    obs = compile_obstacles([box(1.2, -0.25, 1.6, 0.25)])
    res = verify_robot([0, 0, 0], GO2, "PROCEED", (5.0, 0.0), obs, ROOM, [], CFG)
    assert res.decision == "STOP" and res.chosen_input is None
    assert res.reason == "obstacle_intersection"
    avoid = verify_robot([0, 0, 0], GO2, "AVOID_AND_PROCEED", (5.0, 0.0), obs, ROOM, [], CFG)
    assert avoid.decision == "SAFE" and avoid.chosen_index is not None
    assert avoid.certificates[avoid.chosen_index].eta_obs
    assert res.certificates[4].obstacle_index == 0 and res.certificates[4].step is not None


def test_no_corridor_fails_closed_with_replan() -> None:
    res = verify_robot([0, 0, 0], GO2, "PROCEED", (5.0, 0.0), compile_obstacles([]), None, [], CFG)
    assert res.decision == "REPLAN" and res.reason == "no_corridor" and res.chosen_index is None


def test_other_robot_command_blocks_and_names_the_robot() -> None:
    other = other_robot_tube([1.6, 0.0, np.pi], SVEA, (0.5, 0.0), CFG)
    res = verify_robot(
        [0, 0, 0], GO2, "PROCEED", (5.0, 0.0), compile_obstacles([]), ROOM, [("svea", other)], CFG
    )
    assert res.decision == "STOP" and res.reason == "robot_intersection"
    assert all(c.robot_id == "svea" for c in res.certificates)


def test_other_robot_tube_contains_early_stopping_and_slowing(rng: np.random.Generator) -> None:
    tube = other_robot_tube([0.0, 0.0, 0.3], SVEA, (0.8, 0.4), CFG)
    T, sub = 300, 20
    q0 = np.array([0.0, 0.0, 0.3]) + np.array(SVEA.x_radius) * rng.choice([-1.0, 1.0], size=(T, 3))
    v, om, w = random_signals(
        rng,
        T,
        15 * sub,
        np.array([0.4, 0.2]),
        np.array([0.45, 0.3]),
        np.array(SVEA.disturbance),
        "bang",
    )
    stop_at = rng.integers(0, 15 * sub, size=T)
    v[np.arange(15 * sub)[None, :] >= stop_at[:, None]] = 0.0  # robot stops early
    traj = simulate(q0, v, om, w, 0.1 / sub)
    for k in range(15):
        pts = traj[:, k * sub : (k + 1) * sub + 1, :2].reshape(-1, 2)
        z = Zonotope(tube.pos_centers[0, k], tube.pos_generators[0, k])
        assert contains_points(z, pts, tol=1e-12).all()


def test_batched_planning_matches_per_robot_verification() -> None:
    """The service's path (one batch of candidate tubes for the team, then each robot
    evaluated against the others) gives what verifying each robot alone gives."""
    obs = compile_obstacles([box(2.0, 0.8, 2.5, 1.5), box(4.0, -1.0, 4.4, -0.2)])
    states = [np.array([0.0, 0.0, 0.0]), np.array([3.0, 1.0, np.pi])]
    cmds = [np.array([0.5, 0.0]), np.array([0.4, 0.1])]
    committed = [other_robot_tube(states[0], GO2, cmds[0], CFG), other_robot_tube(states[1], SVEA, cmds[1], CFG)]
    requests = [(states[0], GO2, "PROCEED", (6.0, 0.0)), (states[1], SVEA, "AVOID_AND_PROCEED", (0.0, 1.0))]
    planned = plan_candidates(requests, CFG, t_now=0.0)
    batch = [evaluate_candidates(planned[0], obs, ROOM, [("svea", committed[1])], CFG),
             evaluate_candidates(planned[1], obs, ROOM, [("go2", committed[0])], CFG)]
    single0 = verify_robot(
        states[0], GO2, "PROCEED", (6.0, 0.0), obs, ROOM, [("svea", committed[1])], CFG
    )
    single1 = verify_robot(
        states[1], SVEA, "AVOID_AND_PROCEED", (0.0, 1.0), obs, ROOM, [("go2", committed[0])], CFG
    )
    for b, s in ((batch[0], single0), (batch[1], single1)):
        assert (
            b.decision == s.decision
            and b.chosen_index == s.chosen_index
            and b.verdicts == s.verdicts
        )
        assert [c.to_dict() for c in b.certificates] == [c.to_dict() for c in s.certificates]


@pytest.mark.parametrize("mode", MODES)
def test_candidates_respect_input_limits(mode: str) -> None:
    u = generate_candidates(
        [0, 0, 1.0], mode, v_max=1.0, omega_max=1.2, v_cruise=0.8, goal=(-3.0, 2.0)
    )
    assert np.all(np.abs(u[:, 0]) <= 1.0) and np.all(np.abs(u[:, 1]) <= 1.2 + 1e-12)
    if mode in ("HOLD", "STOP"):
        assert u.tolist() == [[0.0, 0.0]]
    elif mode == "REPLAN":
        assert np.all(u[:, 0] == 0.0) and u.shape == (9, 2)
    elif mode == "YIELD":
        # Its own fixed set: waiting, backing off, sidestepping (issue 12).
        assert u.shape == (11, 2) and (u[:, 0] < 0).any() and not u[0].any()
    else:
        assert u.shape == (9, 2) and np.all(u[:, 0] > 0)
    if mode == "TURN_LEFT":
        assert np.all(u[:, 1] > 0)
    if mode == "TURN_RIGHT":
        assert np.all(u[:, 1] < 0)


def test_select_best_is_deterministic_and_only_picks_safe() -> None:
    res = verify_robot(
        [0, 0, 0], GO2, "AVOID_AND_PROCEED", (3.0, 1.0), compile_obstacles([]), ROOM, [], CFG
    )
    assert res.chosen_index is not None
    again = select_best(res.inputs, res.certificates, [0, 0, 0], (3.0, 1.0))
    assert again == res.chosen_index
    assert res.certificates[res.chosen_index].verdict == "SAFE"
    assert (
        select_best(
            res.inputs,
            [c.__class__("STOP", "x", False, True, True) for c in res.certificates],
            [0, 0, 0],
            (3.0, 1.0),
        )
        is None
    )


def test_gate_rejects_bad_inputs_naming_the_argument() -> None:
    obs = compile_obstacles([])
    with pytest.raises(ReachInputError, match="state"):
        verify_robot([np.nan, 0, 0], GO2, "PROCEED", None, obs, ROOM, [], CFG)
    with pytest.raises(ReachInputError, match="mode"):
        verify_robot([0, 0, 0], GO2, "DANCE", None, obs, ROOM, [], CFG)
    with pytest.raises(ReachInputError, match="dt"):
        ReachConfig(dt=-0.1)
    with pytest.raises(ReachInputError, match="steps"):
        ReachConfig(steps=0)
    with pytest.raises(ReachInputError, match="x_radius"):
        RobotReachSpec(
            robot_id="r",
            footprint=Disc(0.1),
            v_max=1,
            omega_max=1,
            v_cruise=1,
            dv=0,
            domega=0,
            x_radius=(-0.1, 0, 0),
        )


def test_cycle_verifies_every_robot_against_the_others_committed_commands() -> None:
    obs = compile_obstacles([box(4.0, -1.0, 4.4, -0.2)])
    go2b = GO2.__class__(**{**GO2.__dict__, "robot_id": "go2b"})
    robots = [
        (np.array([0.0, 0.0, 0.0]), GO2, "PROCEED", (6.0, 0.0), (0.5, 0.0)),
        (np.array([1.6, 0.0, np.pi]), SVEA, "PROCEED", (-3.0, 0.0), (0.5, 0.0)),
        (np.array([0.0, 2.0, 0.0]), go2b, "HOLD", None, (0.0, 0.0)),
    ]
    committed = [(spec.robot_id, other_robot_tube(q, spec, cmd, CFG)) for q, spec, _, _, cmd in robots]
    planned = plan_candidates([r[:4] for r in robots], CFG, t_now=0.0)
    results = [evaluate_candidates(p, obs, ROOM, [c for c in committed if c[0] != p.robot_id], CFG)
               for p in planned]
    # Head-on within reach of each other: both stop, each for the other's commitment.
    assert results[0].decision == "STOP" and results[0].certificates[4].robot_id == "svea"
    assert results[1].decision == "STOP" and results[1].certificates[4].robot_id == "go2"
    assert results[2].decision == "SAFE" and results[2].chosen_input == (0.0, 0.0)


def test_public_api_is_sorted_and_importable() -> None:
    import shared.reach as reach

    assert reach.__all__ == sorted(reach.__all__)
    assert all(hasattr(reach, name) for name in reach.__all__)


def _select_best_over_all_safe(u, certificates, q, g, T, penalty=None):
    """The ranking as it was written before the near-cheapest prefilter: the exact key
    over every SAFE candidate (the oracle of `select_best_unchecked`)."""
    from shared.reach.candidates import HEADING_COST, nominal_endpoints

    safe = [i for i, c in enumerate(certificates) if c.verdict == "SAFE"]
    if not safe:
        return None
    ends = nominal_endpoints(q, u, T)
    d = g - ends
    off = np.abs((np.arctan2(d[:, 1], d[:, 0]) - (q[2] + u[:, 1] * T) + np.pi) % (2.0 * np.pi) - np.pi)
    cost = np.hypot(d[:, 0], d[:, 1]) + HEADING_COST * off + (0.0 if penalty is None else penalty)
    costs, omegas = cost.tolist(), u[:, 1].tolist()
    return min(safe, key=lambda i: (round(costs[i], 9), round(abs(omegas[i]), 9), i))


def test_select_best_picks_what_the_full_ranking_picks_ties_and_near_ties_included() -> None:
    """The ranking only ranks candidates within 2e-9 m of the cheapest: on inputs built
    to tie (repeated and mirrored inputs, the goal dead ahead) and to nearly tie (costs
    1e-9 apart through the penalty), it must pick what the ranking over all SAFE ones picks."""
    from shared.reach.candidates import select_best_unchecked
    from shared.reach.decision import Certificate

    rng = np.random.default_rng(11)
    values_v, values_w = np.array([0.0, 0.2, 0.4, -0.2]), np.array([0.0, 0.5, -0.5, 1.0, -1.0])
    checked = 0
    for _ in range(400):
        b = int(rng.integers(1, 14))
        u = np.column_stack([rng.choice(values_v, b), rng.choice(values_w, b)])
        certs = [Certificate("SAFE" if rng.random() < 0.7 else "STOP", "x", True, True, True) for _ in range(b)]
        q = np.array([0.0, 0.0, 0.0]) if rng.random() < 0.5 else rng.uniform(-1, 1, 3)
        g = np.array([3.0, 0.0]) if rng.random() < 0.5 else rng.uniform(-4, 4, 2)
        penalty = None if rng.random() < 0.5 else rng.integers(0, 4, b) * rng.choice([1e-9, 0.4e-9, 2.1e-9, 0.3])
        want = _select_best_over_all_safe(u, certs, q, g, 1.5, penalty)
        assert select_best_unchecked(u, certs, q, g, 1.5, penalty) == want
        checked += want is not None
    assert checked > 200
