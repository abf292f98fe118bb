"""What a robot is verified against: its team mates' tubes (services/reach/decide.py:
CommandLedger, committed tubes), attacked. They must hold every command a mate may still
be executing, whatever it reports, however old its state, however absurd its numbers.

Found by red-team passes and kept here:
- a sync gate restart starts cycle ids again, and a robot still reporting the last
  cycle of the old run (5000) retired the new run's approval of cycle 1 (ids compared,
  not approval order): the next robot was approved into its way;
- an approval left the ledger at its expiry, but the robot's state in the packet may be
  older than that expiry (it showed v = 0 while the robot was at speed), so the robot's
  stop after the expiry was outside every tube the others were verified against;
- a held mate whose newest stamp is -1e200 (its age 1e200 s), or a mate reporting
  σ_θ = 1e155, overflowed its tube to NaN; NaN meets nothing, so the next robot was
  approved straight at it;
- a restarted reach service started with an empty ledger while a mate still executed
  the previous instance's last command: the next robot was approved into its way, 0.1 s
  and 0.3 s after the restart, where the previous instance refused it.
"""

from __future__ import annotations

import math

from contracts import (
    Action,
    Decision,
    FrameRef,
    GeometricScene,
    Polygon,
    Pose,
    Proposal,
    RobotConstraints,
    RobotState,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
)
from services.agent.settings import AgentSettings
from services.reach.decide import LEDGER_MEMORY_S, CommandLedger, TeamGate
from services.reach.service import ReachService
from services.reach.settings import ReachSettings
from services.settings import Settings
from shared.team import RobotConfig
from tests.reach._team import team_cycle

ROOM = Polygon(exterior=[(-6.0, -6.0), (6.0, -6.0), (6.0, 6.0), (-6.0, 6.0)])
T0 = 100.0


def _gate(cfg: ReachSettings | None = None, *, restarted: bool = False) -> TeamGate:
    """Two Go2-like robots `a` and `b` in an open room, clocks placed at T0. A first start
    (no earlier instance of the gate approved anything), or with `restarted` the gate of
    a reach service as deployed, which may follow an earlier instance."""
    goals = {"a": (4.0, 0.0), "b": (-4.0, 0.0)}
    robots = {rid: RobotConfig(platform="go2", camera=(rid == "a"), footprint_radius=0.3, v_max=0.6, omega_max=1.0,
                               v_cruise=0.5, goal=g) for rid, g in goals.items()}
    if restarted:  # as a deployment builds it: it may be a restart
        gate = ReachService(Settings(robots=robots, reach=cfg or ReachSettings())).gate
    else:
        gate = TeamGate(robots, cfg or ReachSettings(), pedestrian_speed=1.5, pedestrian_accel=None,
                        camera_robot="a", earlier_commands_s=0.0)
    for rid in robots:
        _clock_sample(gate, rid, T0)
    _see(gate, T0)
    return gate


def _see(gate: TeamGate, now: float, cycle_id: int = 1) -> None:
    """A scene of the open room observed 0.2 s before `now`, and a PROCEED proposal."""
    rc = {rid: RobotConstraints(robot_id=rid, inflated={}, terms={}, corridor=ROOM) for rid in gate.robots}
    frame = FrameRef(robot_id="a", camera_id="front", seq=cycle_id, stamp=now - 0.2, width=640, height=480,
                     camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
    assert gate.scene_arrived(GeometricScene(cycle_id=cycle_id, observed_at=now - 0.2, expires_at=now + 2.8,
                                             frame=frame, obstacles=[], free_space=ROOM, robots=rc), now) is None
    assert gate.proposal_arrived(Proposal(cycle_id=cycle_id, stamp=now - 0.1, action=Action.PROCEED, backend="test"),
                                 now) is None


def _clock_sample(gate: TeamGate, rid: str, now: float, **report: int) -> None:
    assert gate.robot_state_arrived(RobotState(robot_id=rid, seq=1, stamp=now - 0.05, last_cmd_t_k=now - 0.06,
                                               last_cmd_received=now - 0.04, **report), rid, now - 0.03)


def _packet(cycle_id: int, now: float, b_ahead: float, state_stamp: float, *, b_stamp: float | None = None,
            b_held: str | None = None, b_sigma_theta: float = 0.005) -> SyncedPacket:
    """`a` at the origin facing +x, `b` `b_ahead` metres in front of it facing `a`, both
    measured standing at `state_stamp` (`b` at `b_stamp` when given)."""
    poses = {"a": (0.0, 0.0, 0.0), "b": (b_ahead, 0.0, math.pi)}
    robots = {rid: SyncedRobotState(
        robot_id=rid, pose=Pose(x=x, y=y, theta=th, sigma_xy=0.01,
                                sigma_theta=b_sigma_theta if rid == "b" else 0.005),
        v=0.0, omega=0.0, yaw_rate=0.0, mode="active", held=b_held if rid == "b" else None,
        streams=[StreamStamp(stream="odom", seq=cycle_id,
                             stamp=b_stamp if rid == "b" and b_stamp is not None else state_stamp)])
        for rid, (x, y, th) in poses.items()}
    return SyncedPacket(cycle_id=cycle_id, stamp=state_stamp, robots=robots, skew=0.0)


def _cycle(gate: TeamGate, packet: SyncedPacket, now: float) -> dict[str, Decision]:
    return team_cycle(gate, packet, now)[1]


def _hold_a(gate: TeamGate, now: float) -> None:
    """The reasoner now asks `a` to hold: its HOLD may be lost (QoS 0), which is what the
    ledger is for; `b` may proceed if its way is clear."""
    assert gate.proposal_arrived(Proposal(cycle_id=2, stamp=now - 0.01, action=Action.PROCEED, backend="test",
                                          per_robot={"a": Action.HOLD}), now) is None


def test_a_report_from_before_a_sync_restart_does_not_retire_the_new_runs_approval() -> None:
    gate = _gate(ReachSettings(reapproval_dwell_s=0.0))  # b is re-verified at once
    first = _cycle(gate, _packet(1, T0, 1.2, T0 - 0.02), T0)  # the first cycle after the sync restart
    assert first["a"].label.moves and first["b"].reason == "robot_intersection"
    # a's agent still reports the last command it applied before the restart.
    _clock_sample(gate, "a", T0 + 0.02, last_applied_cycle=5000)
    assert [e.cycle_id for e in gate.ledger.executing("a", T0)] == [1]
    now = T0 + 1 / 30
    _hold_a(gate, now)
    second = _cycle(gate, _packet(2, now, 1.2, now - 0.02), now)
    assert not second["b"].label.moves and second["b"].reason == "robot_intersection"


def test_a_command_that_ended_after_the_state_was_measured_still_keeps_the_others_away() -> None:
    gate = _gate()
    first = _cycle(gate, _packet(1, T0, 1.25, T0 - 0.02), T0)
    assert first["a"].label.moves and first["a"].verified_until is not None
    expiry = first["a"].verified_until
    # Just after a's command expired (it may have arrived late and run until then, and a
    # is stopping from it now), the synced state of a is still one measured standing,
    # before it started: 0.21 s old, inside the sync gate's bound.
    now = expiry + 0.01
    for rid in ("a", "b"):
        _clock_sample(gate, rid, now)
    _hold_a(gate, now)
    decided = _cycle(gate, _packet(2, now, 1.25, T0 + 0.20), now)
    assert not decided["b"].label.moves and decided["b"].reason == "robot_intersection"


def test_the_ledger_retires_by_approval_order_and_only_on_a_cycle_it_holds() -> None:
    ledger = CommandLedger({})
    ledger.approve("a", (0.5, 0.0), T0 + 0.4, cycle_id=4999)
    ledger.approve("a", (0.3, 0.0), T0 + 0.5, cycle_id=5000)
    ledger.approve("a", (0.2, 0.0), T0 + 0.6, cycle_id=1)  # sync restarted: ids begin again
    assert ledger.applied("a", 5000) and [e.cycle_id for e in ledger.executing("a", T0)] == [5000, 1]
    assert not ledger.applied("a", 77)  # a cycle the ledger never approved (or forgot) retires nothing
    assert [e.cycle_id for e in ledger.executing("a", T0)] == [5000, 1]
    assert ledger.applied("a", 1) and [e.cycle_id for e in ledger.executing("a", T0)] == [1]
    # Entries count from the time the robot's state was measured, not from now.
    assert [e.cycle_id for e in ledger.executing("a", T0 + 0.55)] == [1]
    assert ledger.executing("a", T0 + 0.6) == []
    # An entry is forgotten only LEDGER_MEMORY_S after it ended.
    ledger.approve("a", (0.1, 0.0), T0 + 0.6 + LEDGER_MEMORY_S - 0.01, cycle_id=2)
    assert [e.cycle_id for e in ledger.entries["a"]] == [1, 2]
    ledger.approve("a", (0.1, 0.0), T0 + 0.6 + LEDGER_MEMORY_S + 0.01, cycle_id=3)
    assert [e.cycle_id for e in ledger.entries["a"]] == [2, 3]


def test_a_state_older_than_the_ledgers_memory_is_held_like_a_stale_one() -> None:
    gate = _gate()
    now = T0 + 0.1
    old = now - LEDGER_MEMORY_S - 1.0
    for rid in ("a", "b"):
        # Offsets the gate can place even so (a robot clock far behind the server's is
        # what makes such a state look fresh to the sync gate).
        _clock_sample(gate, rid, now)
    cycle = gate.prepare_cycle(_packet(2, now, 3.0, old), now)
    assert {rid: (d.label.moves, d.reason) for rid, d in cycle.early.items()} == {
        rid: (False, "sync:state_older_than_ledger") for rid in ("a", "b")}


def test_a_mate_whose_numbers_overflow_its_tube_holds_the_team_instead_of_vanishing() -> None:
    now = T0
    # Control: b 3 m ahead, held with an old (but representable) state: a waits for it.
    held = _cycle(_gate(), _packet(1, now, 3.0, now - 0.02, b_stamp=0.0, b_held="stale_input"), now)
    assert not held["a"].label.moves and held["a"].reason == "robot_intersection"
    for packet in (_packet(1, now, 3.0, now - 0.02, b_stamp=-1e200, b_held="stale_input"),
                   _packet(1, now, 3.0, now - 0.02, b_sigma_theta=1e155)):
        decided = _cycle(_gate(), packet, now)
        assert not decided["a"].label.moves and decided["a"].reason.startswith("gate_error"), decided["a"].reason


def test_a_new_clock_epoch_starts_the_offset_estimate_again() -> None:
    # A robot clock stepped by 30 ms, less than the bounds' width, left bounds that no
    # longer held the true offset, and the gate did not hold the robot (red-team
    # finding). The agent now reports a new clock epoch after a step it sees.
    gate = _gate()
    now = T0
    assert gate.offsets["a"].bounds(now) is not None
    assert gate.robot_state_arrived(RobotState(robot_id="a", seq=5, stamp=now + 0.03, clock_epoch=7), "a", now)
    decided = _cycle(gate, _packet(1, now, 3.0, now - 0.02), now)
    assert not decided["a"].label.moves and decided["a"].reason.startswith("clock_offset")
    # A state from before the step, delivered late, does not feed the new estimate.
    assert gate.robot_state_arrived(RobotState(robot_id="a", seq=4, stamp=now - 0.2, last_cmd_t_k=now - 0.3,
                                               last_cmd_received=now - 0.29), "a", now)
    assert gate.offsets["a"].bounds(now) is None
    # Samples of the new epoch (the clock now 30 ms ahead) place the clock again.
    assert gate.robot_state_arrived(RobotState(robot_id="a", seq=6, stamp=now + 0.02, last_cmd_t_k=now - 0.02,
                                               last_cmd_received=now + 0.015, clock_epoch=7), "a", now)
    bounds = gate.offsets["a"].bounds(now)
    assert bounds is not None and bounds.low - 1e-9 <= 0.03 <= bounds.high


def test_a_restarted_gate_holds_until_every_command_the_earlier_instance_approved_has_expired() -> None:
    cfg = ReachSettings(reapproval_dwell_s=0.0)
    old = _gate(cfg)
    first = _cycle(old, _packet(1, T0, 1.2, T0 - 0.02), T0)
    assert first["a"].label.moves and first["b"].reason == "robot_intersection"
    # The service dies and is started again at once; a still executes the old instance's
    # command (until first["a"].verified_until), of which the new ledger knows nothing.
    now = T0 + 0.1
    new = _gate(cfg, restarted=True)
    for rid in ("a", "b"):
        _clock_sample(new, rid, now, last_applied_cycle=1)  # a cycle the new ledger never approved
    _hold_a(new, now)
    cycle = new.prepare_cycle(_packet(2, now, 1.2, now - 0.02), now)
    assert {rid: d.reason.split(":")[0] for rid, d in cycle.early.items()} == {"a": "startup_hold", "b": "startup_hold"}
    assert cycle.drain() == (["held.startup_hold", "held.startup_hold"], [])
    # Until: the longest validity a robot accepts, on the robot's clock, past a state it
    # measured before the restart; on the server's clock with the drift bound.
    until = now + AgentSettings().t_valid_max / (1.0 - cfg.clock_drift_bound)
    assert all(e.inherited and e.until == until for rid in ("a", "b") for e in new.ledger.executing(rid, now))
    # Each robot is released once its state was measured after that (and the allowance).
    later = until + 0.1
    _see(new, later, cycle_id=2)
    for rid in ("a", "b"):
        _clock_sample(new, rid, later)
    released = _cycle(new, _packet(3, later, 1.2, later - 0.02), later)
    assert released["a"].label.moves, released["a"].reason  # (b then waits for a's new command)
    assert not any(d.reason.startswith("startup_hold") for d in released.values())
    # A mate whose state predates that time (0.1 s old, where a's is 0.02 s) may still
    # have been executing the old command since: it is a set any input of its platform
    # may have moved over its state's age, and a is kept out of it.
    mate_state = later - 0.1
    decided = {}
    for restarted in (False, True):
        gate = _gate(cfg, restarted=restarted)
        _cycle(gate, _packet(1, now, 1.2, now - 0.02), now)
        _see(gate, later, cycle_id=2)
        for rid in ("a", "b"):
            _clock_sample(gate, rid, later)
        decided[restarted] = _cycle(gate, _packet(2, later, 1.2, later - 0.02, b_stamp=mate_state), later)
    assert decided[False]["a"].label.moves  # control: a first start, b measured standing
    assert decided[True]["b"].reason.startswith("startup_hold")
    assert not decided[True]["a"].label.moves and decided[True]["a"].reason == "robot_intersection"


def test_inherited_entries_end_only_at_their_expiry() -> None:
    ledger = CommandLedger({})
    ledger.approve("a", (0.3, 0.0), T0 + 0.4, cycle_id=7)
    ledger.inherit("a", [(0.6, 1.0), (-0.6, -1.0)], T0 + 2.0)
    # The robot applied this gate's cycle 7: that retires this gate's older approvals, not
    # the earlier instance's commands (nothing orders those before this gate's first).
    assert ledger.applied("a", 7)
    assert [(e.u, e.inherited) for e in ledger.executing("a", T0)] == [
        ((0.6, 1.0), True), ((-0.6, -1.0), True), ((0.3, 0.0), False)]
    assert [e.cycle_id for e in ledger.executing("a", T0 + 1.0)] == [-1, -1]
    assert ledger.executing("a", T0 + 2.0) == []
