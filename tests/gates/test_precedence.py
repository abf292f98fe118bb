"""Deadlock resolution between robots (issue 12): who goes first, who yields, and what
the reasoners say about it. Pure functions and the rule reasoner; the gate's side (the
yielding robot's verified candidates) is tests/reach/test_yield_and_progress.py.

Two robots whose ways meet head-on used to wait for each other for ever (both WAIT
robot_intersection). The precedence rule must pick exactly one to yield, keep that
choice while the yielding robot backs off, and let go once they have passed.
"""

from __future__ import annotations

import asyncio

import pytest
import shapely

from contracts import (
    Action,
    GeometricScene,
    Polygon,
    Pose,
    RobotConstraints,
    StreamStamp,
    SyncedRobotState,
)
from services.reasoner.backends.base import ReasonerContext
from services.reasoner.backends.ollama import (
    REASONER_SYSTEM_PROMPT,
    build_context_json,
    proposal_schema,
)
from services.reasoner.backends.rules import RuleReasoner
from services.reasoner.decide import ParsedProposal, parse_proposal
from services.reasoner.precedence import (
    PrecedenceBook,
    PrecedenceSettings,
    RobotWay,
    decide_pair,
    distance_to_clear,
    yielding,
)

# A 1.4 m doorway in a wall at x = 5 (free space of two 5 m rooms), eroded by 0.4 m.
ROOMS = shapely.box(0, 0, 10, 5).difference(shapely.box(4.94, 0, 5.06, 1.8)).difference(shapely.box(4.94, 3.2, 5.06, 5))
ERODED = ROOMS.buffer(-0.4)


def _way(rid: str, x: float, y: float, gx: float, gy: float, *, r: float = 0.35, agile: bool = False) -> RobotWay:
    return RobotWay(robot_id=rid, position=(x, y), radius=r, way=((x, y), (gx, gy)), corridor=ERODED,
                    turns_in_place=agile)


def test_the_robot_closer_to_clearing_the_doorway_goes_first():
    near = _way("a", 4.2, 2.5, 8.0, 2.5)  # 0.8 m before the doorway
    far = _way("b", 7.5, 2.5, 2.0, 2.5)   # 2.5 m before it, from the other side
    c = decide_pair(near, far, PrecedenceSettings(rule="clearing"), ["b", "a"])
    assert (c.first, c.yields) == ("a", "b")
    # The narrow stretch decides: a has the doorway (x ≈ 4.6 .. 5.4) just ahead.
    assert c.clearing_m["a"] < c.clearing_m["b"]
    assert distance_to_clear(near, far, 0.5) < 2.0


def test_fixed_priority_follows_the_configured_order_whatever_the_distances():
    near = _way("a", 4.2, 2.5, 8.0, 2.5)
    far = _way("b", 7.5, 2.5, 2.0, 2.5)
    c = decide_pair(near, far, PrecedenceSettings(rule="fixed", priority=("b", "a")), ["a", "b"])
    assert (c.first, c.yields) == ("b", "a")


def test_on_a_tie_the_robot_that_can_turn_on_the_spot_yields():
    a = _way("a", 3.0, 2.5, 8.0, 2.5, agile=True)
    b = _way("b", 7.0, 2.5, 2.0, 2.5)
    c = decide_pair(a, b, PrecedenceSettings(rule="clearing"), ["a", "b"])
    assert c.yields == "a"
    # Without the agility difference, the configured order breaks the tie.
    c2 = decide_pair(_way("a", 3.0, 2.5, 8.0, 2.5), b, PrecedenceSettings(rule="clearing"), ["a", "b"])
    assert c2.first == "a"


def test_the_precedence_is_kept_while_the_yielding_robot_backs_off_and_dropped_once_they_passed():
    book = PrecedenceBook(PrecedenceSettings(rule="clearing"))
    first = book.update([_way("a", 4.2, 2.5, 8.0, 2.5), _way("b", 6.5, 2.5, 2.0, 2.5)])
    assert [(c.first, c.yields) for c in first] == [("a", "b")]
    # b backs off aside and is now farther from clearing than before; a is still coming.
    kept = book.update([_way("a", 4.6, 2.5, 8.0, 2.5), _way("b", 7.2, 3.4, 2.0, 2.5)])
    assert [(c.first, c.yields) for c in kept] == [("a", "b")]
    # a has passed b: neither is in front of the other any more.
    assert book.update([_way("a", 8.0, 2.5, 9.5, 2.5), _way("b", 7.2, 3.4, 2.0, 2.5)]) == []
    assert book.latched == {}


def test_a_robot_whose_way_is_free_goes_first_when_only_the_other_is_blocked():
    # b stands beside the way of a, facing away, and drives off: a's way is blocked by b,
    # b's is not blocked by a. Holding b would keep a blocked for ever.
    book = PrecedenceBook(PrecedenceSettings(rule="fixed", priority=("a", "b")))
    got = book.update([_way("a", 2.0, 0.6, 1.0, 1.25), _way("b", 2.6, 1.6, 9.0, 1.6)])
    assert [(c.first, c.yields, c.one_sided) for c in got] == [("b", "a", True)]


def test_robots_travelling_the_same_way_are_not_in_conflict():
    book = PrecedenceBook()
    assert book.update([_way("a", 2.0, 2.5, 9.0, 2.5), _way("b", 3.0, 2.5, 9.5, 2.5)]) == []
    assert yielding([]) == {}


# -- the rule reasoner and the LLM prompt ----------------------------------------------------


def _state(rid: str, x: float, y: float, th: float) -> SyncedRobotState:
    return SyncedRobotState(robot_id=rid, pose=Pose(x=x, y=y, theta=th), v=0.0, omega=0.0, yaw_rate=0.0,
                            mode="auto", streams=[StreamStamp(stream="odom", seq=1, stamp=1.0)])


def _corridor_context(go2: tuple[float, float], svea: tuple[float, float]) -> ReasonerContext:
    floor = Polygon(exterior=[(0, 0), (12, 0), (12, 2.5), (0, 2.5)])
    lane = Polygon(exterior=[(0.4, 0.4), (11.6, 0.4), (11.6, 2.1), (0.4, 2.1)])
    goals = {"go2": (10.5, 1.25), "svea": (1.5, 1.25)}
    robots = {rid: RobotConstraints(robot_id=rid, inflated={}, terms={}, corridor=lane,
                                    candidate_path=[pos, goals[rid]])
              for rid, pos in (("go2", go2), ("svea", svea))}
    scene = GeometricScene(cycle_id=1, observed_at=1.0, expires_at=2.5, frame=None, obstacles=[], free_space=floor,
                           robots=robots)
    return ReasonerContext(scene=scene, robots={"go2": _state("go2", *go2, 0.0), "svea": _state("svea", *svea, 3.14)},
                           goals=goals)


def test_the_rule_reasoner_makes_one_of_two_head_on_robots_yield_and_the_other_pass():
    reasoner = RuleReasoner(radii={"go2": 0.38, "svea": 0.30}, turns_in_place={"go2": True, "svea": False})
    out = asyncio.run(reasoner.propose(_corridor_context((4.0, 1.25), (7.0, 1.25))))
    assert out["per_robot"] == {"go2": "YIELD", "svea": "AVOID_AND_PROCEED"}  # tie: the agile go2 yields
    assert out["action"] == "YIELD"  # the most restrictive of the two
    assert out["rationale"].startswith("go2: yields to svea")
    # Far apart, nobody yields.
    far = asyncio.run(RuleReasoner().propose(_corridor_context((1.5, 1.25), (10.5, 1.25))))
    assert far["per_robot"] == {"go2": "PROCEED", "svea": "PROCEED"}


@pytest.mark.parametrize("rule", ["fixed", "clearing"])
def test_exactly_one_robot_yields_under_either_rule(rule):
    reasoner = RuleReasoner(radii={"go2": 0.38, "svea": 0.30}, precedence=PrecedenceSettings(rule=rule))
    out = asyncio.run(reasoner.propose(_corridor_context((4.0, 1.25), (7.0, 1.25))))
    assert sorted(out["per_robot"].values()) == ["AVOID_AND_PROCEED", "YIELD"]


def test_yield_is_part_of_the_vocabulary_the_llm_is_given_and_may_answer():
    assert "YIELD" in proposal_schema(["go2", "svea"])["properties"]["action"]["enum"]
    assert "- YIELD:" in REASONER_SYSTEM_PROMPT and "REPLAN > YIELD > AVOID_AND_PROCEED" in REASONER_SYSTEM_PROMPT
    parsed = parse_proposal({"action": "YIELD", "per_robot": {"go2": "yield", "svea": "PROCEED"}}, ["go2", "svea"])
    assert isinstance(parsed, ParsedProposal) and parsed.per_robot["go2"] is Action.YIELD
    ctx = _corridor_context((4.0, 1.25), (7.0, 1.25))
    book = PrecedenceBook()
    from services.reasoner.backends.rules import robot_ways

    conflicts = book.update(robot_ways(ctx, {"go2": 0.38, "svea": 0.30}, lookahead_m=3.0, goal_tolerance_m=0.35))
    digest = build_context_json(ctx, conflicts=conflicts)
    assert digest["conflicts"] == [{"first": "go2", "yields": "svea"}]
    assert build_context_json(ctx)["conflicts"] == []
