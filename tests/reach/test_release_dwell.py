"""The re-approval dwell after a reasoner's hold (issue 12, S3's switching).

The dwell (0.3 s without a withheld decision before motion is approved again) stops the
gate's own verdicts from chattering. A robot the reasoner held (REPLAN, HOLD, STOP
proposals) was not being verified; when the reasoner releases it, the gate approves at
once what it verifies now and would still verify against every person aged by the
dwell, and keeps the dwell otherwise (near a person whose set outgrows the candidate
within it), and always after its own refusal or a fail-closed input within the dwell.
Driven on TeamGate with explicit times, on the reach benchmark's scenes.
"""

from __future__ import annotations

from contracts import (
    Action,
    Decision,
    Proposal,
    RobotState,
    Sigma,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
)
from services.reach.bench import _settings, bench_scene
from services.reach.decide import TeamGate
from tests.reach._team import team_cycle

DT = 1.0 / 30.0


def _lab(dynamic: bool, pedestrian_speed: float = 1.5):
    scene, poses, t_scene = bench_scene(2, dynamic=dynamic)
    s = _settings(scene)
    gate = TeamGate(s.robots, s.reach, pedestrian_speed=pedestrian_speed, pedestrian_accel=None,
                    camera_robot=s.camera_robot, earlier_commands_s=0.0)  # a first start
    now = t_scene + 0.05
    for rid in s.robots:
        assert gate.robot_state_arrived(RobotState(robot_id=rid, seq=1, stamp=now - 0.05, last_cmd_t_k=now - 0.06,
                                                   last_cmd_received=now - 0.04), rid, now - 0.03)
    assert gate.scene_arrived(scene, now) is None
    return gate, poses, now


def _cycle(gate: TeamGate, poses, k: int, now: float) -> dict[str, Decision]:
    robots = {rid: SyncedRobotState(robot_id=rid, pose=poses[rid], v=0.0, omega=0.0, yaw_rate=0.0, mode="active",
                                    streams=[StreamStamp(stream="odom", seq=k, stamp=now - 0.02)])
              for rid in ("go2", "svea")}
    return team_cycle(gate, SyncedPacket(cycle_id=k, stamp=now - 0.02, robots=robots, skew=0.0), now)[1]


def _held_then_released(gate: TeamGate, poses, now: float, first: Action | None, cycles: int = 12) -> dict[str, Decision]:
    """`cycles` cycles under `first` (None: no proposal yet), then a PROCEED proposal."""
    if first is not None:
        assert gate.proposal_arrived(Proposal(cycle_id=1, stamp=now - 0.05, action=first, backend="test"), now) is None
    for k in range(cycles):
        held = _cycle(gate, poses, k + 1, now + k * DT)
        assert all(not d.label.moves for d in held.values())
    t = now + cycles * DT
    assert gate.proposal_arrived(Proposal(cycle_id=2, stamp=t - 0.01, action=Action.PROCEED, backend="test"), t) is None
    return _cycle(gate, poses, cycles + 1, t)


def test_a_robot_released_by_the_reasoner_is_approved_at_once_where_nothing_moves():
    gate, poses, now = _lab(dynamic=False)
    released = _held_then_released(gate, poses, now, Action.REPLAN)
    assert all(d.sigma is Sigma.SAFE and d.label.moves for d in released.values()), \
        {r: d.reason for r, d in released.items()}  # (before: "reapproval_dwell" for both)


def test_after_a_fail_closed_hold_within_the_dwell_the_dwell_stays():
    gate, poses, now = _lab(dynamic=False)
    # No proposal yet (HOLD no_proposal, fail-closed), then a REPLAN for less than the dwell.
    for k in range(3):
        assert {d.reason for d in _cycle(gate, poses, k + 1, now + k * DT).values()} == {"no_proposal"}
    released = _held_then_released(gate, poses, now + 3 * DT, Action.REPLAN, cycles=4)
    assert all(d.reason.startswith("reapproval_dwell") for d in released.values()), \
        {r: d.reason for r, d in released.items()}
    # Only proposals held it for the dwell: released at once.
    gate, poses, now = _lab(dynamic=False)
    released = _held_then_released(gate, poses, now, Action.HOLD)
    assert all(d.sigma is Sigma.SAFE for d in released.values())


def test_near_a_person_whose_set_would_outgrow_the_approval_within_the_dwell_the_dwell_stays():
    # The benchmark's person is near the Go2, far from the SVEA (pedestrian bound 0.4 m/s:
    # the Go2's cruise fan is provable now, not against the person 0.3 s older).
    gate, poses, now = _lab(dynamic=True, pedestrian_speed=0.4)
    released = _held_then_released(gate, poses, now, Action.REPLAN)
    assert released["go2"].reason.startswith("reapproval_dwell"), released["go2"].reason  # verified SAFE, dwelling
    assert released["svea"].sigma is Sigma.SAFE and released["svea"].label.moves, released["svea"].reason


def test_a_failing_release_check_keeps_the_dwell_and_is_reported(monkeypatch):
    import services.reach.decide as decide

    gate, poses, now = _lab(dynamic=False)
    assert gate.proposal_arrived(Proposal(cycle_id=1, stamp=now - 0.05, action=Action.REPLAN, backend="test"), now) is None
    for k in range(12):
        _cycle(gate, poses, k + 1, now + k * DT)

    def broken(*args, **kwargs):
        raise RuntimeError("engine bug")

    t = now + 12 * DT
    assert gate.proposal_arrived(Proposal(cycle_id=2, stamp=t - 0.01, action=Action.PROCEED, backend="test"), t) is None
    robots = {rid: SyncedRobotState(robot_id=rid, pose=poses[rid], v=0.0, omega=0.0, yaw_rate=0.0, mode="active",
                                    streams=[StreamStamp(stream="odom", seq=13, stamp=t - 0.02)])
              for rid in ("go2", "svea")}
    cycle = gate.prepare_cycle(SyncedPacket(cycle_id=13, stamp=t - 0.02, robots=robots, skew=0.0), t)
    committed, planned = gate.plan_tubes(cycle)
    monkeypatch.setattr(decide, "plan_candidates", broken)  # the release check's own planning fails
    for rid in gate.robots:
        decision, result = gate.verify(cycle, rid, committed, planned)
        assert decision.sigma is Sigma.SAFE
        assert gate.settle(cycle, rid, decision, result, committed).reason.startswith("reapproval_dwell")
    _, errors = cycle.drain()
    assert [(rid, type(exc)) for rid, _, exc in errors] == [("go2", RuntimeError), ("svea", RuntimeError)]
