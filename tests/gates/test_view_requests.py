"""The liveness half of DESIGN rule 7: a camera-less robot whose way is unobserved makes
the rule reasoner ask an idle camera robot to look there; bad view targets are refused."""

from __future__ import annotations

import asyncio

from contracts import GeometricScene, Polygon, Pose, RobotConstraints, StreamStamp, SyncedRobotState
from services.reasoner.backends.base import ReasonerContext
from services.reasoner.backends.rules import RuleReasoner
from services.reasoner.decide import ParsedProposal, Refusal, parse_proposal


def _state(rid: str, x: float, y: float, camera: bool) -> SyncedRobotState:
    streams = [StreamStamp(stream="odom", seq=1, stamp=1.0)] + ([StreamStamp(stream="camera", seq=1, stamp=1.0)] if camera else [])
    return SyncedRobotState(robot_id=rid, pose=Pose(x=x, y=y, theta=0.0), v=0.0, omega=0.0, yaw_rate=0.0,
                            mode="auto", streams=streams)


def _context(unobserved: tuple[float, float] | None, go2_at: tuple[float, float]) -> ReasonerContext:
    square = Polygon(exterior=[(0, 0), (10, 0), (10, 5), (0, 5)])
    robots = {rid: RobotConstraints(robot_id=rid, inflated={}, terms={}, corridor=square,
                                    unobserved_ahead=unobserved if rid == "svea" else None)
              for rid in ("go2", "svea")}
    scene = GeometricScene(cycle_id=1, observed_at=1.0, expires_at=2.5, frame=None, obstacles=[], free_space=square,
                           robots=robots)
    return ReasonerContext(scene=scene, robots={"go2": _state("go2", *go2_at, True), "svea": _state("svea", 1.0, 1.0, False)},
                           goals={"go2": (2.0, 4.0), "svea": (8.0, 1.0)})


def test_an_arrived_camera_robot_is_asked_to_look_at_the_unobserved_way():
    out = asyncio.run(RuleReasoner().propose(_context((2.5, 1.0), go2_at=(2.0, 4.0))))
    assert out["per_robot"]["go2"] == "REPLAN"
    assert out["view_targets"] == {"go2": [2.5, 1.0]}


def test_a_busy_camera_robot_keeps_its_task_and_a_known_way_asks_nothing():
    busy = asyncio.run(RuleReasoner().propose(_context((2.5, 1.0), go2_at=(0.5, 4.0))))
    assert "view_targets" not in busy and busy["per_robot"]["go2"] != "REPLAN"
    known = asyncio.run(RuleReasoner().propose(_context(None, go2_at=(2.0, 4.0))))
    assert "view_targets" not in known and known["per_robot"]["go2"] == "HOLD"


def test_view_targets_must_be_finite_points_of_known_robots():
    ok = parse_proposal({"action": "HOLD", "view_targets": {"go2": [1.0, 2.0]}}, ["go2", "svea"])
    assert isinstance(ok, ParsedProposal) and ok.view_targets == {"go2": (1.0, 2.0)}
    for bad, reason in (({"go2": [float("nan"), 1.0]}, "schema_invalid"), ({"r9": [1.0, 1.0]}, "unknown_robot"),
                        ({"go2": "north"}, "schema_invalid"), ([1, 2], "schema_invalid")):
        out = parse_proposal({"action": "HOLD", "view_targets": bad}, ["go2", "svea"])
        assert isinstance(out, Refusal) and out.reason == reason, bad
