"""Every refusal test in the gates refuses on NaN (DESIGN rule 10), even for a value that
slipped past the contracts (`model_construct` skips validation, as a bug would)."""

from __future__ import annotations

import math

import pytest

from contracts import GeometricScene, LatencyTrace, Pose, Proposal, SyncedRobotState
from services.reach.decide import CycleInputs, fail_closed_reason
from services.reach.settings import ReachSettings
from shared.geometry.convert import GeometryRejection
from tests.geometry._scenes import interp_with, run

NAN = math.nan


def _inputs(*, expires_at: float = 11.0, proposal_stamp: float = 10.0, now: float = 10.0) -> CycleInputs:
    state = SyncedRobotState(robot_id="go2", pose=Pose(x=0, y=0, theta=0), v=0, omega=0, yaw_rate=0, mode="active",
                             streams=[])
    scene = GeometricScene.model_construct(cycle_id=1, observed_at=9.9, expires_at=expires_at, frame=None,
                                           obstacles=[], hazards=[], free_space=None, robots={"go2": None}, goal=None,
                                           trace=LatencyTrace())
    proposal = Proposal.model_construct(cycle_id=1, stamp=proposal_stamp, action="PROCEED", per_robot={},
                                        rationale="", backend="t", scene_cycle_id=None, trace=LatencyTrace())
    return CycleInputs(cycle_id=1, now=now, sensor_stamp=now, state=state, scene=scene, scene_invalid=None,
                       proposal=proposal, trace=LatencyTrace())


def test_reach_admits_a_fresh_scene_and_proposal():
    assert fail_closed_reason(_inputs(), ReachSettings()) is None


@pytest.mark.parametrize("kw,reasons", [
    ({"expires_at": NAN}, ("stale_scene",)),
    ({"now": NAN}, ("stale_scene", "clock_offset")),
    ({"proposal_stamp": NAN}, ("stale_proposal",)),
])
def test_reach_refuses_nan_ages(kw, reasons):
    out = fail_closed_reason(_inputs(**kw), ReachSettings())
    assert out is not None and out.startswith(reasons), out


def test_geometry_refuses_a_nan_frame_stamp():
    interp = interp_with([])
    bad = interp.model_copy(update={"frame": interp.frame.model_copy(update={"stamp": NAN})})
    with pytest.raises(GeometryRejection) as exc:
        run(bad)
    assert exc.value.reason == "scene_expired"
