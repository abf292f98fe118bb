"""Gate 4's decision module (services/reach/decide.py) and the service's command ledger,
on a scene produced by the geometry gate itself (services.reach.bench.bench_scene).

What a reviewer asks of the only code allowed to say SAFE: it refuses before the engine
on every missing, stale, invalid or NaN input, with the reason; it never verifies motion
the reasoner asked to withhold; its approvals carry the verified tube; the inter-robot
check sees exactly the commands another robot may still execute; and an exception in the
engine ends in an explicit HOLD with a counter, never in silence.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

from contracts import (
    Action,
    Decision,
    DecisionLabel,
    LatencyTrace,
    Proposal,
    Sigma,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
)
from contracts import topics as T
from services.reach.decide import (
    CycleInputs,
    committed_tubes_for,
    decide_robot,
    fail_closed_reason,
    others_of,
)
from services.reach.service import ReachService
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import ServiceContext


def _state(lab: dict[str, Any], rid: str, v: float = 0.0, omega: float = 0.0) -> SyncedRobotState:
    return SyncedRobotState(robot_id=rid, pose=lab["poses"][rid], v=v, omega=omega, yaw_rate=omega, mode="active",
                            streams=[StreamStamp(stream="odom", seq=1, stamp=lab["now"] - 0.02)])


def _proposal(lab: dict[str, Any], action: Action = Action.PROCEED, age: float = 0.1) -> Proposal:
    return Proposal(cycle_id=1, stamp=lab["now"] - age, action=action, backend="test")


def _inputs(lab: dict[str, Any], rid: str = "go2", **over: Any) -> CycleInputs:
    base = dict(cycle_id=7, now=lab["now"], sensor_stamp=lab["now"] - 0.02, state=_state(lab, rid),
                scene=lab["scene"], scene_invalid=None, proposal=_proposal(lab), trace=LatencyTrace())
    base.update(over)
    return CycleInputs(**base)  # type: ignore[arg-type]


def _decide(lab: dict[str, Any], inp: CycleInputs, rid: str = "go2") -> tuple[Decision, Any]:
    svc = ReachService(lab["settings"])
    gate = svc.gate
    gate.scene = inp.scene if inp.scene is not None else lab["scene"]
    others = others_of(rid, committed_tubes_for(gate.robots, {r: _state(lab, r) for r in gate.robots}, {},
                                                now=lab["now"], latency={r: 0.07 for r in gate.robots}, cfg=svc.cfg))
    return decide_robot(inp, gate.robots[rid], gate.robot_sets(rid, lab["now"]), others, svc.cfg, latency=0.07)


# -- fail_closed_reason ----------------------------------------------------------------


def test_good_inputs_reach_the_engine(lab):
    assert fail_closed_reason(_inputs(lab), lab["settings"].reach) is None


@pytest.mark.parametrize(("over", "reason"), [
    ({"scene": None}, "no_scene"),
    ({"now_shift": 10.0}, "stale_scene"),
    ({"now_shift": math.nan}, ("stale_scene", "clock_offset")),
    ({"scene_invalid": "schema_invalid"}, "scene_invalid:schema_invalid"),
    ({"robot": "ghost"}, "robot_not_in_scene"),
    ({"proposal": None}, "no_proposal"),
    ({"proposal_age": 5.0}, "stale_proposal"),
])
def test_missing_stale_invalid_or_nan_inputs_refuse_with_their_reason(lab, over, reason):
    # A NaN `now` is refused as an unplaceable scene age; a NaN proposal age as stale.
    over = dict(over)
    kw: dict[str, Any] = {}
    if "now_shift" in over:
        kw["now"] = lab["now"] + over.pop("now_shift")
    if "robot" in over:
        kw["state"] = _state(lab, "go2").model_copy(update={"robot_id": over.pop("robot")})
    if "proposal_age" in over:
        kw["proposal"] = _proposal(lab, age=over.pop("proposal_age"))
    kw.update(over)
    got = fail_closed_reason(_inputs(lab, **kw), lab["settings"].reach)
    assert got is not None and got.startswith(reason)
    if not math.isfinite(kw.get("now", 0.0)):
        return  # a Decision cannot even be stamped with NaN (contracts carry finite numbers)
    d, result = _decide(lab, _inputs(lab, **kw))
    assert d.label is DecisionLabel.HOLD and d.sigma is Sigma.UNSAFE and result is None
    assert d.reason.startswith(reason) and d.u_safe.v == 0.0 and d.u_safe.omega == 0.0


# -- decide_robot ------------------------------------------------------------------------


@pytest.mark.parametrize(("action", "label"), [(Action.HOLD, DecisionLabel.WAIT), (Action.REPLAN, DecisionLabel.WAIT),
                                               (Action.STOP, DecisionLabel.CAUTION)])
def test_a_withholding_proposal_is_never_verified_into_motion(lab, action, label):
    d, result = _decide(lab, _inputs(lab, proposal=_proposal(lab, action)))
    assert result is None and d.verdict is None
    assert d.label is label and d.sigma is Sigma.UNSAFE and d.reason == f"proposal_{action.value.lower()}"


def test_an_approval_carries_its_verified_tube_and_input(lab):
    d, result = _decide(lab, _inputs(lab))
    assert d.sigma is Sigma.SAFE and d.label.moves and result is not None and result.decision == "SAFE"
    assert (d.u_safe.v, d.u_safe.omega) == result.chosen_input and (d.u_safe.v, d.u_safe.omega) != (0.0, 0.0)
    # Executing for the commitment (commit_s), then the stop manoeuvre inside the same tube.
    cfg = lab["settings"].reach
    assert d.tube[0].t0 == pytest.approx(lab["now"]) and d.tube[0].t0 < d.verified_until < d.tube[-1].t1
    assert d.verified_until == pytest.approx(lab["now"] + cfg.commit_s)
    assert len(d.tube) < cfg.steps  # commitment + stop, not the paper's 1.5 s
    assert d.certificate and d.certificate["decision"] == "SAFE"


def test_the_initial_set_covers_the_commands_the_robot_may_be_executing(lab):
    """Noise budget (issue 12): over the state's age the robot may already run a command
    of the ledger faster than the speed it measured (actuator lag): the initial set grows
    with the fastest of them, not only with the measured input."""
    from services.reach.decide import initial_radius

    model = ReachService(lab["settings"]).gate.robots["go2"]
    state = _state(lab, "go2", v=0.1)
    cfg = lab["settings"].reach
    alone = initial_radius(state, model, 0.2, cfg)
    ledger = initial_radius(state, model, 0.2, cfg, [(0.6, 0.0), (0.2, -0.9)])
    assert ledger[0] == pytest.approx(alone[0] + (0.6 - 0.1) * 0.2)
    assert ledger[2] > alone[2]
    # Localisation enters once, k_σ·σ, the same k_σ as O⁺'s placement terms.
    assert initial_radius(state, model, 0.0, cfg)[0] == pytest.approx(cfg.k_sigma * state.pose.sigma_xy)


def test_with_no_corridor_left_the_gate_refuses(lab):
    scene = lab["scene"]
    rc = scene.robots["go2"].model_copy(update={"corridor": None})
    bare = scene.model_copy(update={"robots": {**scene.robots, "go2": rc}})
    d, _ = _decide(lab, _inputs(lab, scene=bare))
    assert d.sigma is Sigma.UNSAFE and not d.label.moves


# -- the service: executing-command ledger and the gate_error path ----------------------------


def test_the_ledger_holds_every_unexpired_approval_until_the_robot_reports_a_newer_one():
    from services.reach.decide import CommandLedger

    now = 100.0
    ledger = CommandLedger({})
    ledger.approve("go2", (0.3, 0.0), now + 0.5, cycle_id=1)
    ledger.approve("go2", (0.2, 0.1), now + 0.8, cycle_id=2)
    ledger.approve("svea", (0.4, 0.0), now - 0.1, cycle_id=1)  # already expired
    assert [e.u for e in ledger.executing("go2", now)] == [(0.3, 0.0), (0.2, 0.1)]
    assert ledger.executing("svea", now) == []
    assert [e.u for e in ledger.executing("go2", now + 0.6)] == [(0.2, 0.1)]  # the first expired
    ledger.approve("go2", (0.1, 0.0), now + 2.0, cycle_id=3)
    ledger.applied("go2", 3)  # the robot applied cycle 3: it never returns to older ones
    assert [e.u for e in ledger.executing("go2", now + 0.6)] == [(0.1, 0.0)]


def _broken_sets(settings: Any) -> ReachService:
    """Fault injection at the gate's seam: compiling the sets raises."""
    svc = ReachService(settings, earlier_commands_s=0.0)

    def broken(robot_id: str, now: float, **kw: Any) -> None:
        raise ZeroDivisionError("injected")

    svc.gate.robot_sets = broken  # type: ignore[method-assign]
    return svc


def test_an_engine_exception_ends_in_an_explicit_hold_with_a_counter(lab):
    packet = SyncedPacket(cycle_id=3, stamp=lab["now"] - 0.02, skew=0.0,
                          robots={r: _state(lab, r) for r in ("go2", "svea")})
    seen, counters = asyncio.run(_run_packet(lab, packet, svc=_broken_sets(lab["settings"])))
    assert {d.robot_id for d in seen} == {"go2", "svea"}
    assert all(d.label is DecisionLabel.HOLD and d.sigma is Sigma.UNSAFE for d in seen)
    assert all(d.reason == "gate_error:ZeroDivisionError" for d in seen)
    assert counters["rejected.gate_error"] == 2


# -- partial packets: a robot the sync gate holds, a robot missing from the packet -------


def _age_state(lab: dict[str, Any], rid: str, age: float, *, held: str | None = None) -> SyncedRobotState:
    return _state(lab, rid).model_copy(update={
        "streams": [StreamStamp(stream=s, seq=1, stamp=lab["now"] - age) for s in ("odom", "imu", "state")],
        "held": held})


async def _run_packet(lab: dict[str, Any], packet: SyncedPacket, svc: ReachService | None = None,
                      clock: Any = None) -> tuple[list[Decision], dict[str, int]]:
    broker = MemoryBroker()
    # (A first start: no earlier instance of the gate approved anything.)
    svc = svc if svc is not None else ReachService(lab["settings"], earlier_commands_s=0.0)
    bus = broker.client("reach")
    await bus.start()
    svc.ctx = ServiceContext(name="reach", instance="t", bus=bus, clock=clock or SimClock(lab["now"]))
    svc.gate.scene, svc.gate.proposal = lab["scene"], _proposal(lab)
    for est in svc.gate.offsets.values():  # clocks the gate can place: the engine is reached
        est.telemetry(lab["now"] - 0.05, lab["now"] - 0.03)
        est.echo(lab["now"] - 0.06, lab["now"] - 0.04, lab["now"] - 0.03)
    seen: list[Decision] = []
    probe = broker.client("probe")
    await probe.start()

    async def on(msg: Any) -> None:
        seen.append(Decision.from_bytes(msg.payload))

    await probe.subscribe(T.ALL_DECISIONS, on)
    await svc.on_packet(packet, None)  # type: ignore[arg-type]
    await broker.settle()
    return seen, dict(svc.ctx.counters)


def test_a_robot_held_by_sync_holds_alone_and_stays_in_the_others_view_with_its_age(lab, monkeypatch):
    import services.reach.decide as reach_decide

    seen_states: list[Any] = []
    real = reach_decide.committed_tubes_for

    def recording(robots, states, executing, *, now, latency, cfg, specs=None):
        seen_states.append((dict(states), dict(latency), now))
        return real(robots, states, executing, now=now, latency=latency, cfg=cfg, specs=specs)

    monkeypatch.setattr(reach_decide, "committed_tubes_for", recording)
    held = "stale_input: newest svea/odom is 0.800s old > max_age 0.25s"
    packet = SyncedPacket(cycle_id=3, stamp=lab["now"], skew=0.0,
                          robots={"go2": _age_state(lab, "go2", 0.02), "svea": _age_state(lab, "svea", 0.8, held=held)})
    seen, counters = asyncio.run(_run_packet(lab, packet))
    by = {d.robot_id: d for d in seen}
    assert by["svea"].label is DecisionLabel.HOLD and by["svea"].sigma is Sigma.UNSAFE
    assert by["svea"].reason == f"sync:{held}" and counters["held.sync"] == 1
    assert not by["go2"].reason.startswith(("sync:", "robot_unplaced"))
    # go2 was checked against svea's old state, grown by at least its 0.8 s of age.
    states, latency, now = seen_states[0]
    assert states["svea"].held == held and latency["svea"] >= now - (lab["now"] - 0.8)


def test_a_robot_missing_from_the_packet_holds_every_robot(lab):
    """The old gate skipped a robot absent from the packet (a counter only) and verified
    the others as if it were not there: fail open once packets can be partial."""
    packet = SyncedPacket(cycle_id=3, stamp=lab["now"], skew=0.0, robots={"go2": _age_state(lab, "go2", 0.02)})
    seen, counters = asyncio.run(_run_packet(lab, packet))
    assert {d.robot_id for d in seen} == {"go2", "svea"}
    assert all(d.label is DecisionLabel.HOLD and d.sigma is Sigma.UNSAFE for d in seen)
    assert all(d.reason.startswith("robot_unplaced:svea") for d in seen)
    assert counters["held.robot_unplaced"] == 2 and counters["rejected.robot_missing_from_packet"] == 1
    # A robot without a state has no committed tube: nothing may stand in for it.
    svc = ReachService(lab["settings"])
    tubes = committed_tubes_for(svc.gate.robots, {"go2": _state(lab, "go2")}, {}, now=lab["now"],
                                latency={"go2": 0.07}, cfg=svc.cfg)
    assert set(tubes) == {"go2"}


def test_every_robots_tubes_start_at_the_instant_its_latency_is_measured_at(lab, monkeypatch):
    """Robots are decided one after another; the old gate measured every state's age once,
    at the packet's arrival, while a later robot's tubes started later. The cycle now
    takes one instant for everything: every tube starts at it and every latency covers
    the state's age at it, however long the cycle then takes."""
    import services.reach.decide as reach_decide

    got: list[tuple[float, dict[str, float]]] = []
    starts: list[float] = []
    real, real_plan = reach_decide.committed_tubes_for, reach_decide.plan_candidates

    def recording(robots, states, executing, *, now, latency, cfg, specs=None):
        got.append((now, dict(latency)))
        return real(robots, states, executing, now=now, latency=latency, cfg=cfg, specs=specs)

    def planning(requests, config, *, t_now):
        starts.append(t_now)
        return real_plan(requests, config, t_now=t_now)

    monkeypatch.setattr(reach_decide, "committed_tubes_for", recording)
    monkeypatch.setattr(reach_decide, "plan_candidates", planning)
    clock = SimClock(lab["now"])
    ticks = iter(range(1, 1000))
    real_now = clock.now
    monkeypatch.setattr(clock, "now", lambda: real_now() + 0.3 * next(ticks))
    packet = SyncedPacket(cycle_id=3, stamp=lab["now"], skew=0.0,
                          robots={r: _age_state(lab, r, 0.02) for r in ("go2", "svea")})
    asyncio.run(_run_packet(lab, packet, clock=clock))
    assert len(got) == 1 and starts == [got[0][0]]
    now, latency = got[0]
    for r in ("go2", "svea"):
        assert latency[r] >= now - (lab["now"] - 0.02)
