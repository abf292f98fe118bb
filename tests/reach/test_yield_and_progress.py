"""The gate's half of issue 12: a yielding robot's verified candidates, no spinning on
the spot, and the car's gear change inside its tube.

Every rule here only chooses among candidates the predicates found SAFE, or withholds;
the tests check both halves: what it picks, and that it never picks what failed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely

from contracts import Action, LatencyTrace, Pose, Proposal, StreamStamp, SyncedRobotState
from services.reach.decide import (
    CycleInputs,
    RobotModel,
    RobotRequest,
    RobotSets,
    detour_target,
    label_for,
    path_target,
    progress_rule,
    reach_config,
    reach_spec,
    refine_result,
)
from services.reach.settings import ReachSettings
from shared.reach import (
    STOP,
    compile_corridor,
    compile_obstacles,
    generate_candidates,
    select_yield,
    verify_robot,
)
from shared.team import RobotConfig

CFG = ReachSettings()


def _model(car: bool = False) -> RobotModel:
    # (platform go2: its stop manoeuvre, decel 2.0, omega_decel 3.0, lag 0.15)
    return RobotModel(robot_id="r", config=RobotConfig(
        platform="go2", footprint_radius=0.3, v_max=0.6, omega_max=1.0, v_cruise=0.4, dv=0.05, domega=0.05,
        disturbance=(0.06, 0.05, 0.08), max_curvature=1.6 if car else None))


def _state(x: float, y: float, th: float, v: float = 0.0, w: float = 0.0) -> SyncedRobotState:
    return SyncedRobotState(robot_id="r", pose=Pose(x=x, y=y, theta=th, sigma_xy=0.01, sigma_theta=0.005), v=v,
                            omega=w, yaw_rate=w, mode="auto", streams=[StreamStamp(stream="odom", seq=1, stamp=0.0)])


def _sets(free: shapely.Geometry, blocks: list[shapely.Geometry]) -> RobotSets:
    return RobotSets(obstacles=compile_obstacles(blocks), obstacle_ids=tuple(f"o{i}" for i in range(len(blocks))),
                     corridor=compile_corridor(free), raw_footprints=(), corridor_shape=free)


def _inputs(state: SyncedRobotState, executing: tuple[tuple[float, float], ...] = ()) -> CycleInputs:
    return CycleInputs(cycle_id=1, now=0.0, sensor_stamp=0.0, state=state, scene=None, scene_invalid=None,
                       proposal=Proposal(cycle_id=1, stamp=0.0, action=Action.AVOID_AND_PROCEED, backend="t"),
                       trace=LatencyTrace(), executing=executing)


def _verify(state: SyncedRobotState, mode: str, goal, sets: RobotSets, model: RobotModel | None = None,
            executing: tuple[tuple[float, float], ...] = ()):
    model = model or _model()
    spec = reach_spec(model, state, (0.03, 0.03, 0.015), executing)
    q = (state.pose.x, state.pose.y, state.pose.theta)
    return q, spec, verify_robot(q, spec, mode, goal, sets.obstacles, sets.corridor, [], reach_config(CFG))


# -- YIELD candidates -----------------------------------------------------------------------


def test_yield_candidates_wait_back_off_and_sidestep_within_the_platform_limits():
    u = generate_candidates((0, 0, 0), "YIELD", v_max=0.6, omega_max=1.0, v_cruise=0.4, turn_in_place=True)
    rows = {tuple(np.round(r, 3)) for r in u}
    assert (0.0, 0.0) in rows and (-0.2, 0.0) in rows and (-0.1, 0.0) in rows  # wait, back off, slowly
    assert (0.0, 0.5) in rows and (0.0, -0.5) in rows  # turns on the spot where the platform can
    assert all(abs(v) <= 0.6 and abs(w) <= 1.0 for v, w in u)
    car = generate_candidates((0, 0, 0), "YIELD", v_max=0.6, omega_max=1.0, v_cruise=0.4, turn_in_place=False)
    assert not any(v == 0.0 and w != 0.0 for v, w in car)  # a car cannot turn on the spot


def test_a_yielding_robot_backs_off_the_other_robots_way_then_waits():
    free = shapely.box(0, 0, 10, 5)
    sets = _sets(free, [])
    st = _state(5.0, 2.5, math.pi)  # facing the robot it yields to, standing on its way
    way = [(8.0, 2.5), (2.0, 2.5)]
    q, _, res = _verify(st, "YIELD", None, sets)
    i = select_yield(res.inputs, res.certificates, q, [way], clear_m=1.2, horizon=1.5)
    assert i is not None and res.inputs[i].any()  # it moves: on the way is not clear of it
    # Already clear of the way: it waits (the (0, 0) candidate), nothing else.
    q2, _, res2 = _verify(_state(5.0, 4.0, math.pi), "YIELD", None, sets)
    j = select_yield(res2.inputs, res2.certificates, q2, [way], clear_m=1.2, horizon=1.5)
    assert j is not None and not res2.inputs[j].any()


def test_the_yield_choice_never_picks_a_candidate_the_predicates_refused():
    free = shapely.box(0, 0, 10, 5)
    q, _, res = _verify(_state(5.0, 2.5, math.pi), "YIELD", None, _sets(free, []))
    way = [(8.0, 2.5), (2.0, 2.5)]
    best = select_yield(res.inputs, res.certificates, q, [way], clear_m=1.2)
    assert best is not None
    # Fault injection: the chosen one (and every moving one) fails verification.
    refused = [dataclasses.replace(c, verdict=STOP) if res.inputs[k].any() else c
               for k, c in enumerate(res.certificates)]
    again = select_yield(res.inputs, refused, q, [way], clear_m=1.2)
    assert again is not None and not res.inputs[again].any()
    assert select_yield(res.inputs, [dataclasses.replace(c, verdict=STOP) for c in res.certificates], q, [way],
                        clear_m=1.2) is None


def test_yield_motion_is_labelled_as_a_deviation_and_waiting_as_wait():
    free = shapely.box(0, 0, 10, 5)
    _, _, res = _verify(_state(5.0, 2.5, math.pi), "YIELD", None, _sets(free, []))
    moving = next(k for k, u in enumerate(res.inputs) if u[0] < 0 and res.certificates[k].verdict == "SAFE")
    chosen = dataclasses.replace(res, chosen_index=moving, chosen_input=tuple(map(float, res.inputs[moving])))
    assert label_for(Action.YIELD, chosen, CFG).value == "AVOID_AND_PROCEED"
    still = dataclasses.replace(res, chosen_index=0, chosen_input=(0.0, 0.0))
    assert label_for(Action.YIELD, still, CFG).value == "WAIT"


# -- progress: no spinning -----------------------------------------------------------------------


def _boxed(open_side: float | None) -> RobotSets:
    """O⁺ all around (5, 2.5) at 0.15 m from the centre, except a 0.5 m gap toward
    `open_side`: room to turn on the spot, none to translate (but through the gap). O⁺
    is in centre-point space: the robot's reference point reaches ~0.2 m ahead within
    its 0.4 s execution phase and the stop."""
    ring = shapely.Point(5.0, 2.5).buffer(1.5).difference(shapely.Point(5.0, 2.5).buffer(0.15))
    if open_side is not None:
        gap = shapely.LineString([(5.0, 2.5), (5.0 + 2 * math.cos(open_side), 2.5 + 2 * math.sin(open_side))])
        ring = ring.difference(gap.buffer(0.25))
    parts = list(getattr(ring, "geoms", [ring]))
    return _sets(shapely.box(0, 0, 10, 5), parts)


def test_a_boxed_in_robot_holds_instead_of_turning_on_the_spot_for_ever():
    sets = _boxed(None)
    st = _state(5.0, 2.5, 0.0)
    q, spec, res = _verify(st, "AVOID_AND_PROCEED", (9.0, 2.5), sets)
    assert res.decision == "SAFE" and res.chosen_input is not None and res.chosen_input[0] == 0.0  # a turn
    out, note = progress_rule(res, q, spec, _inputs(st), sets, [], CFG)
    assert out.decision == "REPLAN" and out.chosen_input is None and out.reason.startswith("no_progress")


def test_a_turn_on_the_spot_that_leads_to_a_free_heading_is_kept_and_reported():
    sets = _boxed(math.pi / 2)  # the way out is to the left
    st = _state(5.0, 2.5, 0.0)
    q, spec, res = _verify(st, "AVOID_AND_PROCEED", (5.0, 4.8), sets)
    assert res.chosen_input is not None and res.chosen_input[0] == 0.0 and res.chosen_input[1] > 0.0
    out, note = progress_rule(res, q, spec, _inputs(st), sets, [], CFG)
    assert out.decision == "SAFE" and out.chosen_input == res.chosen_input
    assert note is not None and note.startswith("turn_to_exit")
    assert out.certificates[out.chosen_index].verdict == "SAFE"


def test_a_turn_in_progress_is_never_reversed():
    sets = _boxed(math.pi / 2)
    st = _state(5.0, 2.5, 0.0)
    # The robot is still executing a right turn on the spot; its goal is now to the left.
    q, spec, res = _verify(st, "AVOID_AND_PROCEED", (5.0, 4.8), sets, executing=((0.0, -0.5),))
    assert res.chosen_input is not None and res.chosen_input[1] > 0.0
    out, _ = progress_rule(res, q, spec, _inputs(st, executing=((0.0, -0.5),)), sets, [], CFG)
    assert out.chosen_input is None or out.chosen_input[1] < 0.0  # keeps turning right, or holds


def test_after_an_approval_is_cut_short_a_robot_creeps_and_only_on_verified_candidates():
    """`creep_first` (the robot's last approval was withdrawn at once, as facing a doorway
    jamb): a translating CREEP candidate is preferred to the cruise fan's, and it is one
    the predicates found SAFE; without it the cruise candidate stands."""
    sets = _sets(shapely.box(0, 0, 10, 5), [shapely.box(5.9, 1.5, 6.5, 3.5)])  # a wall 0.9 m ahead
    st = _state(5.0, 2.5, 0.0)
    q, spec, res = _verify(st, "PROCEED", (9.0, 2.5), sets)
    assert res.decision == "SAFE" and res.chosen_input is not None and res.chosen_input[0] > 0.3  # cruise
    request = RobotRequest(state=q, spec=spec, mode=Action.PROCEED, target=(9.0, 2.5), view=None,
                           base={"dynamic_scene": False})
    kept, _ = refine_result(_inputs(st), request, _model(), sets, res, [], CFG)
    assert kept.chosen_input == res.chosen_input
    crept, _ = refine_result(_inputs(st), dataclasses.replace(request, creep_first=True), _model(), sets, res, [],
                             CFG)
    assert crept.chosen_input is not None and 0.0 < crept.chosen_input[0] <= 0.25 * 0.4 + 1e-9
    assert crept.certificates[crept.chosen_index].verdict == "SAFE"
    # Near people (a dynamic scene) the cruise candidate stands: creeping there stutters.
    near, _ = refine_result(_inputs(st), dataclasses.replace(request, creep_first=True, base={"dynamic_scene": True}),
                            _model(), sets, res, [], CFG)
    assert near.chosen_input == res.chosen_input


# -- steering targets ------------------------------------------------------------------------------


def test_the_target_lines_up_with_a_doorway_before_entering_it():
    path = [(3.0, 1.0), (5.5, 2.5), (9.0, 2.5)]  # a sharp turn into a doorway at x ≈ 5.5
    far = path_target(path, (4.0, 1.6), 2.0)
    assert far == pytest.approx((5.0, 2.5))  # the approach point on the doorway's line
    assert path_target(path, (5.05, 2.5), 2.0) == pytest.approx((5.5, 2.5))  # lined up: the corner
    assert path_target([(0.0, 0.0), (9.0, 0.0)], (1.0, 0.0), 1.0) == pytest.approx((2.0, 0.0))


def test_a_robot_standing_in_the_way_is_passed_on_the_side_away_from_it():
    lane = shapely.box(0, 0, 12, 2.5)
    other = {"o": ((6.0, 1.9), 0.5)}  # standing near the north wall, 2 m ahead
    t = detour_target((7.0, 1.25), (8.0, 1.25), other, 0.3, 0.5, lane)
    assert t[1] < 1.0 and 6.0 < t[0] < 8.0  # moves over to the south side before it
    assert detour_target((7.0, 1.25), (8.0, 1.25), {"o": ((3.0, 1.9), 0.5)}, 0.3, 0.5, lane) == (7.0, 1.25)
    # Beyond a wall (not in the same stretch of free space) it does not count.
    rooms = shapely.box(0, 0, 12, 2.5).difference(shapely.box(5.9, 0, 6.1, 2.0))
    assert detour_target((7.0, 1.0), (8.0, 1.0), {"o": ((5.5, 1.0), 0.5)}, 0.3, 0.5, rooms) == (7.0, 1.0)


# -- the car's gear change ------------------------------------------------------------------------


def _bicycle_yaw_rates(v0: float, steer0: float, v_cmd: float, w_cmd: float, *, L: float = 0.32,
                       tau_v: float = 0.3, tau_s: float = 0.04, rate: float = 8.0, T: float = 1.0) -> np.ndarray:
    """Yaw rates of a kinematic bicycle with first-order speed and steering lags (the
    simulated SVEA's model, here with steering faster than its speed) switching from
    (v0, steer0) to the command (v_cmd, w_cmd)."""
    h = 0.002
    v, s = v0, steer0
    target = math.atan(w_cmd * L / v_cmd)
    out = []
    for _ in range(int(T / h)):
        v += (v_cmd - v) * h / tau_v
        s += max(-rate * h, min(rate * h, (target - s) * h / tau_s))
        out.append(v * math.tan(s) / L)
    return np.array(out)


def test_a_car_changing_gear_keeps_its_yaw_rate_inside_the_widened_execution_hull():
    # Forward at 0.24 m/s with the wheels full left, then a reverse arc to the right.
    kappa = 1.6
    current = (0.24, 0.24 * math.tan(0.48) / 0.32)
    cand = np.array([[-0.2, 0.3]])
    w = _bicycle_yaw_rates(current[0], 0.48, cand[0, 0], cand[0, 1])
    spec = reach_spec(_model(car=True), _state(0, 0, 0, *current), (0.03, 0.03, 0.015))
    lo, hi = spec.execution_hull(cand)
    assert lo[0, 1] - spec.domega <= w.min() and w.max() <= hi[0, 1] + spec.domega
    # Fault injection: the hull of the endpoint inputs alone (no curvature bound) misses
    # the moment the car still rolls forward with its wheels already steered right.
    plain = dataclasses.replace(spec, max_curvature=None)
    lo0, hi0 = plain.execution_hull(cand)
    assert w.min() < lo0[0, 1] - spec.domega
    assert kappa * (max(-lo[0, 0], hi[0, 0]) + spec.dv) == pytest.approx(-lo[0, 1])


# -- the re-approval dwell and creeping --------------------------------------------------------


def test_creeping_past_a_robot_skips_the_reapproval_dwell_only_where_no_person_is_in_the_scene():
    from contracts import Decision, DecisionLabel, Sigma, Verdict
    from services.reach.decide import apply_reapproval_dwell

    def decision(v: float, dynamic: bool, mode: Action = Action.AVOID_AND_PROCEED) -> Decision:
        return Decision(cycle_id=7, robot_id="r", stamp=10.0, sensor_stamp=9.95, label=DecisionLabel.PROCEED,
                        sigma=Sigma.SAFE, verdict=Verdict.SAFE, reason="verified", u_safe={"v": v, "omega": 0.0},
                        verified_until=11.0, t_state=9.95, valid_until_robot=11.0, dynamic_scene=dynamic,
                        proposal=mode)

    withheld = (9.95, DecisionLabel.WAIT)
    assert apply_reapproval_dwell(decision(0.1, False), withheld, CFG).sigma is Sigma.SAFE  # creeping past, static
    assert apply_reapproval_dwell(decision(0.1, False, Action.YIELD), withheld, CFG).sigma is Sigma.SAFE
    assert apply_reapproval_dwell(decision(0.1, True), withheld, CFG).sigma is Sigma.UNSAFE  # a person near
    assert apply_reapproval_dwell(decision(0.4, False), withheld, CFG).sigma is Sigma.UNSAFE  # not creeping
    assert apply_reapproval_dwell(decision(0.1, False, Action.PROCEED), withheld, CFG).sigma is Sigma.UNSAFE
    # It never turns a withheld decision into an approval.
    held = decision(0.1, False).model_copy(update={"sigma": Sigma.UNSAFE, "label": DecisionLabel.WAIT})
    assert apply_reapproval_dwell(held, withheld, CFG) == held


# -- team-level holds before any tube (services/reach/decide.py:early_hold) -------------

def test_early_holds_fail_closed_for_the_team_in_order() -> None:
    from services.reach.decide import early_hold

    st = _state(0.0, 0.0, 0.0)
    assert early_hold("r", st, missing=[], unplaced=[]) is None
    missing = early_hold("r", None, missing=["r"], unplaced=[])
    assert missing is not None and missing.reason == "robot_unplaced:r"
    assert "rejected.robot_missing_from_packet" in missing.counters
    held = early_hold("r", st.model_copy(update={"held": "stale_input:odom"}), missing=["x"], unplaced=["y"])
    assert held is not None and held.reason == "sync:stale_input:odom"  # its own hold comes first
    other = early_hold("r", st, missing=["x"], unplaced=[])
    assert other is not None and other.reason == "robot_unplaced:x"  # a robot nobody can place holds everyone
    clock = early_hold("r", st, missing=[], unplaced=["y"])
    assert clock is not None and clock.reason.startswith("clock_offset: clock of y")
    # Its own unplaceable clock is fail_closed_reason's (with the robot's own reason).
    assert early_hold("y", st, missing=[], unplaced=["y"]) is None
