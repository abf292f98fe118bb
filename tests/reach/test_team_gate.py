"""Gate 4's team cycle as a pure object (services/reach/decide.py:TeamGate): driven here
with explicit times and no bus, clock or service, as a reader of the decision code would.

What a reviewer asks: a cycle's approvals enter the ledger before the next robot is
evaluated and stay there for later cycles; the same inputs give the same decisions; a
scene or event from the future, an older scene and telemetry on another robot's topic
are refused by name; an invalidating event holds until a newer scene arrives.
"""

from __future__ import annotations

from typing import Any

from contracts import (
    Action,
    Decision,
    FailureEvent,
    Proposal,
    RobotState,
    Sigma,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
)
from services.reach.decide import TeamGate
from tests.reach._team import team_cycle


def _gate(lab: dict[str, Any]) -> TeamGate:
    s = lab["settings"]
    gate = TeamGate(s.robots, s.reach, pedestrian_speed=1.5, pedestrian_accel=None, camera_robot=s.camera_robot,
                    earlier_commands_s=0.0)  # a first start: no earlier instance approved anything
    now = lab["now"]
    for rid in s.robots:  # clocks the gate can place: stamps and command echoes of each robot
        assert gate.robot_state_arrived(RobotState(robot_id=rid, seq=1, stamp=now - 0.05, last_cmd_t_k=now - 0.06,
                                                   last_cmd_received=now - 0.04), rid, now - 0.03)
    return gate


def _packet(lab: dict[str, Any], cycle_id: int, now: float) -> SyncedPacket:
    robots = {rid: SyncedRobotState(robot_id=rid, pose=lab["poses"][rid], v=0.0, omega=0.0, yaw_rate=0.0,
                                    mode="active", streams=[StreamStamp(stream="odom", seq=cycle_id,
                                                                        stamp=now - 0.02)])
              for rid in ("go2", "svea")}
    return SyncedPacket(cycle_id=cycle_id, stamp=now - 0.02, robots=robots, skew=0.0)


def _cycle(gate: TeamGate, packet: SyncedPacket, now: float, counted: tuple[str, ...] = ()) -> dict[str, Decision]:
    """One cycle; `counted`: the refusals it must count (and the service log), nothing
    else (a clean cycle counts nothing)."""
    cycle, out = team_cycle(gate, packet, now)
    assert cycle.drain() == (list(counted), [])
    return out


def _ready(lab: dict[str, Any]) -> TeamGate:
    gate = _gate(lab)
    assert gate.scene_arrived(lab["scene"], lab["now"]) is None
    assert gate.proposal_arrived(Proposal(cycle_id=1, stamp=lab["now"] - 0.1, action=Action.PROCEED, backend="test"),
                                 lab["now"]) is None
    return gate


def test_one_cycle_without_a_bus_approves_and_the_ledger_keeps_it_for_the_next(lab):
    gate, now = _ready(lab), lab["now"]
    decisions = _cycle(gate, _packet(lab, 1, now), now)
    approved = [rid for rid, d in decisions.items() if d.sigma is Sigma.SAFE and d.label.moves]
    assert approved, {rid: d.reason for rid, d in decisions.items()}
    for rid in approved:
        d = decisions[rid]
        assert [e.u for e in gate.ledger.executing(rid, now)] == [(d.u_safe.v, d.u_safe.omega)]
    # The next cycle starts from that ledger: the approved command may still be executing.
    nxt = gate.prepare_cycle(_packet(lab, 2, now + 0.033), now + 0.033)
    for rid in approved:
        assert (decisions[rid].u_safe.v, decisions[rid].u_safe.omega) in nxt.inputs[rid].executing


def test_the_same_inputs_give_the_same_decisions(lab):
    now = lab["now"]
    a = _cycle(_ready(lab), _packet(lab, 1, now), now)
    b = _cycle(_ready(lab), _packet(lab, 1, now), now)
    assert {r: d.model_dump() for r, d in a.items()} == {r: d.model_dump() for r, d in b.items()}


def test_future_and_older_scenes_and_foreign_telemetry_are_refused_by_name(lab):
    gate, now = _ready(lab), lab["now"]
    scene = lab["scene"]
    assert gate.scene_arrived(scene.model_copy(update={"observed_at": now + 1e6}), now) == "future_scene"
    assert gate.scene_arrived(scene.model_copy(update={"observed_at": scene.observed_at - 1.0}), now) == "older_scene"
    assert gate.scene is scene
    assert not gate.robot_state_arrived(RobotState(robot_id="go2", seq=2, stamp=now - 0.01), "svea", now)  # on svea's topic
    assert not gate.robot_state_arrived(RobotState(robot_id="cart", seq=2, stamp=now - 0.01), "cart", now)  # not in the team


def test_an_event_holds_every_robot_until_a_newer_scene_and_a_forged_one_is_refused(lab):
    gate, now = _ready(lab), lab["now"]
    scene = lab["scene"]
    ev = FailureEvent(stage="scene", reason="vlm_timeout", stamp=now, frame_stamp=scene.observed_at + 0.01)
    assert gate.event_arrived(ev, "geometry", now) == "event_stage_mismatch"  # another service's topic
    assert gate.event_arrived(ev.model_copy(update={"frame_stamp": now + 1e6}), "scene", now) == "future_event"
    assert gate.invalid is None
    assert gate.event_arrived(ev, "scene", now) is None and gate.invalid == ("vlm_timeout", ev.frame_stamp)
    held = _cycle(gate, _packet(lab, 1, now), now, counted=("rejected.scene_invalid",) * 2)
    assert all(not d.label.moves and "vlm_timeout" in d.reason for d in held.values()), \
        {r: d.reason for r, d in held.items()}
    newer = scene.model_copy(update={"observed_at": ev.frame_stamp, "cycle_id": scene.cycle_id + 1})
    assert gate.scene_arrived(newer, now) is None and gate.invalid is None


def test_a_scene_failure_tied_to_no_frame_holds_every_robot_until_a_newer_scene(lab):
    # An exception or an unpublishable scene in gate 3 has no frame stamp: it held for
    # one cycle only, the next SAFE decision replacing the command service's HOLD.
    gate, now = _ready(lab), lab["now"]
    ev = FailureEvent(stage="geometry", reason="run_error", stamp=now)
    assert gate.event_arrived(ev, "geometry", now) is None and gate.invalid == ("run_error", now)
    for k in (1, 2):  # not just the next cycle
        held = _cycle(gate, _packet(lab, k, now + 0.033 * k), now + 0.033 * k,
                      counted=("rejected.scene_invalid",) * 2)
        assert all(not d.label.moves and d.reason == "scene_invalid:run_error" for d in held.values())
    assert gate.event_arrived(ev.model_copy(update={"stamp": now + 1e6}), "geometry", now) == "future_event"
    newer = lab["scene"].model_copy(update={"observed_at": now, "cycle_id": lab["scene"].cycle_id + 1})
    assert gate.scene_arrived(newer, now) is None and gate.invalid is None


def test_a_sync_hold_of_named_robots_leaves_the_scene_to_the_others_and_a_frame_or_team_failure_does_not(lab):
    # The sync gate holds a robot whose own streams are late (`admit_robots`): the event
    # names it, and the state packet carries it as held. The scene stays valid for the
    # team; a failure about a frame (frame_stamp) or the whole team (no robots) still
    # invalidates it.
    gate, now = _ready(lab), lab["now"]
    robot_hold = FailureEvent(stage="sync", reason="sync_violation", stamp=now, robots=["svea"])
    assert gate.event_arrived(robot_hold, "sync", now) is None and gate.invalid is None
    # The next cycle decides on the scene as before the event (the held robot's own
    # state would come held in the packet): no robot is withheld for the scene.
    decided = _cycle(gate, _packet(lab, 1, now), now)
    assert not any(d.reason.startswith("scene_invalid") for d in decided.values()), \
        {r: d.reason for r, d in decided.items()}
    assert any(d.sigma is Sigma.SAFE and d.label.moves for d in decided.values())
    frame = robot_hold.model_copy(update={"robots": [], "frame_stamp": lab["scene"].observed_at + 0.01})
    assert gate.event_arrived(frame, "sync", now) is None and gate.invalid == ("sync_violation", frame.frame_stamp)
    gate.invalid = None
    team = robot_hold.model_copy(update={"robots": []})
    assert gate.event_arrived(team, "sync", now) is None and gate.invalid == ("sync_violation", now)
    gate.invalid = None
    # Naming robots frees no other stage: a geometry failure naming one still holds all.
    geometry = FailureEvent(stage="geometry", reason="run_error", stamp=now, robots=["svea"])
    assert gate.event_arrived(geometry, "geometry", now) is None and gate.invalid == ("run_error", now)


def test_a_proposal_from_the_future_is_refused_and_would_never_open_the_gate(lab):
    # Only `now - stamp <= max age` was checked: a proposal stamped 10^6 s ahead never
    # went stale, and after 600 s of reasoner silence it still gave PROCEED.
    gate, now = _ready(lab), lab["now"]
    taken = gate.proposal
    future = Proposal(cycle_id=9, stamp=now + 1e6, action=Action.PROCEED, backend="hostile")
    assert gate.proposal_arrived(future, now) == "future_proposal" and gate.proposal is taken
    gate.proposal = future  # had it been taken, the cycle refuses it too
    held = _cycle(gate, _packet(lab, 1, now), now, counted=("rejected.stale_proposal",) * 2)
    assert all(not d.label.moves and d.reason.startswith("stale_proposal") for d in held.values())


def test_a_reasoner_failure_withdraws_the_proposal_until_a_newer_one(lab):
    # The reasoner's loop crashed (run_error) after its last PROCEED: the gate kept that
    # proposal in force for its whole 3 s life (red-team finding).
    gate, now = _ready(lab), lab["now"]
    assert gate.event_arrived(FailureEvent(stage="reasoner", reason="run_error", stamp=now), "reasoner", now) is None
    held = _cycle(gate, _packet(lab, 1, now), now, counted=("rejected.proposal_invalid",) * 2)
    assert all(not d.label.moves and d.reason == "proposal_invalid:run_error" for d in held.values())
    older = FailureEvent(stage="reasoner", reason="timeout", stamp=now - 1.0)
    fresh = Proposal(cycle_id=2, stamp=now, action=Action.PROCEED, backend="test")
    assert gate.proposal_arrived(fresh, now) is None
    assert gate.event_arrived(older, "reasoner", now) is None and gate.proposal is fresh  # about an older one
    assert gate.event_arrived(older.model_copy(update={"stamp": now + 1e6}), "reasoner", now) == "future_event"
