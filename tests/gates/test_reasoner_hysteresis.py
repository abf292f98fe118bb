"""The rule reasoner's holds that keep a robot's issued decision steady (issue 12: S3
switched its decision 0.82 times per robot per second, the paper 0.476).

Two rules, both only ever more restrictive than the per-robot rules:
- a robot proposed STOP (inside an O⁺) stays STOP while the rules would only swap it to
  REPLAN (its way still blocked): both hold it, only the label flipped (CAUTION/WAIT);
- a robot whose way runs into a team mate the rules hold short of its goal (or released
  but not yet moving), with no room in its corridor to pass it, waits behind it (REPLAN)
  instead of being steered beside it, where it stopped in the mate's way.
"""

from __future__ import annotations

import asyncio

from contracts import GeometricScene, Polygon, Pose, RobotConstraints, StreamStamp, SyncedRobotState
from services.reasoner.backends.base import ReasonerContext
from services.reasoner.backends.rules import RuleReasoner

RADII = {"go2": 0.38, "svea": 0.30}
GOALS = {"go2": (11.0, 1.25), "svea": (11.0, 1.25)}


def _state(rid: str, x: float, y: float, v: float = 0.0) -> SyncedRobotState:
    return SyncedRobotState(robot_id=rid, pose=Pose(x=x, y=y, theta=0.0), v=v, omega=0.0, yaw_rate=0.0,
                            mode="auto", streams=[StreamStamp(stream="odom", seq=1, stamp=1.0)])


def _square(x: float, y: float, r: float) -> Polygon:
    return Polygon(exterior=[(x - r, y - r), (x + r, y - r), (x + r, y + r), (x - r, y + r)])


def _context(*, go2=(4.0, 1.25), svea=(2.4, 1.25), width: float = 2.5, person: tuple[float, float] | None = (5.6, 1.25),
             person_r: float = 0.7, go2_v: float = 0.0) -> ReasonerContext:
    """A corridor `width` wide along x, the Go2 ahead of the SVEA, both driving to x = 11;
    a person's O⁺ (square, half-width `person_r`) in both robots' sets, and no candidate
    path for the Go2 while it blocks its way (rule 4: REPLAN)."""
    floor = Polygon(exterior=[(0, 0), (12, 0), (12, width), (0, width)])
    robots = {}
    for rid, pos in (("go2", go2), ("svea", svea)):
        r = RADII[rid]
        lane = Polygon(exterior=[(r, r), (12 - r, r), (12 - r, width - r), (r, width - r)])
        inflated = {"p1": _square(*person, person_r)} if person is not None else {}
        blocked = person is not None and rid == "go2"
        robots[rid] = RobotConstraints(robot_id=rid, inflated=inflated, terms={}, corridor=lane,
                                       candidate_path=[] if blocked else [pos, GOALS[rid]])
    scene = GeometricScene(cycle_id=1, observed_at=1.0, expires_at=2.5, frame=None, obstacles=[], free_space=floor,
                           robots=robots)
    return ReasonerContext(scene=scene, robots={"go2": _state("go2", *go2, v=go2_v), "svea": _state("svea", *svea)},
                           goals=GOALS)


def _propose(reasoner: RuleReasoner, ctx: ReasonerContext) -> dict[str, str]:
    return asyncio.run(reasoner.propose(ctx))["per_robot"]


def test_a_robot_stopped_inside_an_inflated_obstacle_stays_stopped_until_its_way_is_clear():
    reasoner = RuleReasoner(radii=RADII)
    # The person's O⁺ grows over the waiting Go2: STOP (rule 1).
    assert _propose(reasoner, _context(person=(4.6, 1.25), person_r=0.8))["go2"] == "STOP"
    # It shrinks off the robot, still across its way: rule 4 alone would say REPLAN.
    assert _propose(RuleReasoner(radii=RADII), _context(person=(5.6, 1.25)))["go2"] == "REPLAN"
    assert _propose(reasoner, _context(person=(5.6, 1.25)))["go2"] == "STOP"
    # The way clears: released (and a new stop latches afresh).
    assert _propose(reasoner, _context(person=None))["go2"] == "PROCEED"
    assert _propose(reasoner, _context(person=(5.6, 1.25)))["go2"] == "REPLAN"


def test_a_robot_waits_behind_a_held_team_mate_it_has_no_room_to_pass():
    reasoner = RuleReasoner(radii=RADII)
    out = _propose(reasoner, _context())
    # The SVEA's own way (2 m ahead) is clear of the person: the rules alone say PROCEED,
    # and the gate would steer it beside the Go2 in a corridor with no room to pass.
    assert out == {"go2": "REPLAN", "svea": "REPLAN"}
    assert "svea: waits behind go2" in asyncio.run(RuleReasoner(radii=RADII).propose(_context()))["rationale"]
    # The Go2 is released by the rules but the gate still holds it (standing): the SVEA
    # still waits; once the Go2 is measured moving, the SVEA follows.
    assert _propose(reasoner, _context(person=None)) == {"go2": "PROCEED", "svea": "REPLAN"}
    assert _propose(reasoner, _context(person=None, go2_v=0.3)) == {"go2": "PROCEED", "svea": "PROCEED"}
    # And standing again (e.g. the gate withholds it a cycle) is not held: never held since.
    assert _propose(reasoner, _context(person=None)) == {"go2": "PROCEED", "svea": "PROCEED"}


def test_a_team_mate_that_was_never_held_or_can_be_passed_does_not_hold_the_robot():
    # At the start both robots stand, and nobody was held: the SVEA follows the Go2.
    assert _propose(RuleReasoner(radii=RADII), _context(person=None)) == {"go2": "PROCEED", "svea": "PROCEED"}
    # A room wide enough to pass the held Go2 (r_i + r_j + margin = 1.18 m beside it).
    wide = _context(width=5.0)
    assert _propose(RuleReasoner(radii=RADII), wide) == {"go2": "REPLAN", "svea": "PROCEED"}
    # A held robot behind the SVEA (not in front of it) does not hold it.
    behind = _context(go2=(1.0, 1.25), svea=(2.6, 1.25), person=(1.9, 1.25), person_r=0.3)
    assert _propose(RuleReasoner(radii=RADII), behind) == {"go2": "REPLAN", "svea": "PROCEED"}
