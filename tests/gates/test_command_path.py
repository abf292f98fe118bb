"""The command path (issue 10): platform limits, sequence order, one clock, the ledger.

Each test reproduces a fault the old code let through (forged or replayed packets, a
stale HOLD lowering the sequence mark, a lost HOLD erasing a robot's command from the
inter-robot check, cross-clock freshness) and checks that it now refuses or holds.
"""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from contracts import (
    CommandPacket,
    Decision,
    DecisionLabel,
    Pose,
    Sigma,
    StreamStamp,
    SyncedRobotState,
    Verdict,
)
from services.agent.decide import CommandGuard, PlatformLimits
from services.command.decide import CommandLimits, compose
from services.command.settings import CommandSettings
from services.reach.decide import (
    ClockView,
    CommandLedger,
    RobotModel,
    clock_reason,
    committed_after_approval,
    committed_tubes_for,
    initial_radius,
    others_of,
    reach_config,
    reach_spec,
    valid_until_robot,
)
from services.reach.settings import ReachSettings
from shared.clock_offset import ClockOffsetEstimator
from shared.reach import (
    Disc,
    ReachConfig,
    RobotReachSpec,
    StopManoeuvre,
    compile_obstacles,
    evaluate_candidates,
    plan_candidates,
    verify_robot,
)
from shared.team import RobotConfig

LIMITS = PlatformLimits(v_max=0.6, omega_max=1.0, t_valid_max=2.0)


def _safe(seq: int, t: float, *, v: float = 0.3, epoch: int = 0, T_valid: float = 1.5) -> CommandPacket:
    return CommandPacket(robot_id="go2", seq=seq, epoch=epoch, cycle_id=seq, t_k=t, t_state=t, T_valid=T_valid,
                         u_safe={"v": v, "omega": 0.0}, d=DecisionLabel.PROCEED, sigma=Sigma.SAFE, reason="verified")


def _hold(seq: int, t: float, *, epoch: int = 0) -> CommandPacket:
    return CommandPacket(robot_id="go2", seq=seq, epoch=epoch, cycle_id=seq, t_k=t, T_valid=1.5,
                         u_safe={"v": 0.0, "omega": 0.0}, d=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, reason="r")


# -- platform limits -------------------------------------------------------------------


@pytest.mark.parametrize(("update", "field"), [
    ({"u_safe": {"v": 5.0, "omega": 0.0}}, "v"),
    ({"u_safe": {"v": 1e308, "omega": 0.0}}, "v"),
    ({"u_safe": {"v": math.nan, "omega": 0.0}}, "v"),
    ({"u_safe": {"v": 0.3, "omega": -3.0}}, "omega"),
    ({"u_safe": {"v": 0.3, "omega": math.inf}}, "omega"),
    ({"T_valid": 1e9}, "T_valid"),
    ({"T_valid": math.inf}, "T_valid"),
    ({"T_valid": math.nan}, "T_valid"),
    ({"t_state": math.nan}, "t_state"),
])
def test_the_agent_refuses_commands_outside_its_platform_limits(update, field) -> None:
    g = CommandGuard("go2", LIMITS)
    raw = _safe(1, 10.0).model_dump()
    raw.update(update)
    pkt = CommandPacket.model_construct(**{**raw, "u_safe": _safe(1, 10.0).u_safe.model_construct(**raw["u_safe"])
                                           if isinstance(raw["u_safe"], dict) else raw["u_safe"]})
    out = g.on_packet(pkt, now=10.05, mono=10.05)
    assert (out.v, out.accepted, out.reason) == (0.0, False, f"outside_limits:{field}")
    assert g.on_packet(_safe(2, 10.05), now=10.06, mono=10.06).v == 0.3  # a good one is still followed


def test_the_command_service_turns_no_out_of_limit_decision_into_motion() -> None:
    base = dict(cycle_id=1, robot_id="go2", stamp=10.0, sensor_stamp=9.9, label=DecisionLabel.PROCEED,
                sigma=Sigma.SAFE, verdict=Verdict.SAFE, reason="verified", verified_until=11.4, t_state=9.9,
                valid_until_robot=11.4)
    lim = CommandLimits(v_max=0.6, omega_max=1.0)
    cfg = CommandSettings()
    good = Decision(**base, u_safe={"v": 0.4, "omega": 0.2})
    assert compose(good, now=10.0, seq=1, cfg=cfg, limits=lim).sigma is Sigma.SAFE
    for u in ({"v": 5.0, "omega": 0.0}, {"v": 0.4, "omega": 2.0}, {"v": math.nan, "omega": 0.0}):
        forged = good.model_copy(update={"u_safe": good.u_safe.model_construct(**u)})
        pkt = compose(forged, now=10.0, seq=2, cfg=cfg, limits=lim)
        assert pkt.sigma is Sigma.UNSAFE and pkt.u_safe.v == 0.0 and pkt.reason.startswith("outside_limits")
    no_stamp = good.model_copy(update={"t_state": None})
    assert compose(no_stamp, now=10.0, seq=3, cfg=cfg, limits=lim).reason.startswith("outside_limits")
    nan_stamp = good.model_copy(update={"sensor_stamp": math.nan})
    assert compose(nan_stamp, now=10.0, seq=4, cfg=cfg, limits=lim).sigma is Sigma.UNSAFE


# -- sequence order --------------------------------------------------------------------


def test_a_stale_hold_never_lowers_the_sequence_mark() -> None:
    """Reproduction of the issue: seq 100 applied, a stale HOLD with seq 50, then the old
    SAFE seq 60 was applied again. Now the HOLD stops the robot, the mark stays at 100."""
    g = CommandGuard("go2", LIMITS)
    assert g.on_packet(_safe(100, 10.0), now=10.0, mono=10.0).v == 0.3
    stop = g.on_packet(_hold(50, 9.0), now=10.1, mono=10.1)
    assert stop.v == 0.0 and stop.accepted  # stopping is always allowed
    assert g.last_seq == 100
    assert g.on_packet(_safe(60, 10.1), now=10.15, mono=10.15).reason == "old_seq"


def test_a_replay_after_a_stop_is_refused() -> None:
    g = CommandGuard("go2", LIMITS)
    last = _safe(7, 10.0)
    g.on_packet(last, now=10.0, mono=10.0)
    g.on_packet(_hold(8, 10.05), now=10.05, mono=10.05)
    out = g.on_packet(last, now=10.06, mono=10.06)  # the last SAFE packet, replayed within its validity
    assert (out.v, out.reason) == (0.0, "old_seq")


def test_reordered_packets_never_apply_an_older_command() -> None:
    rng = random.Random(3)
    for _ in range(200):
        pkts = [(_safe(s, 10.0 + 0.03 * s, v=0.01 * s) if rng.random() < 0.7 else _hold(s, 10.0 + 0.03 * s))
                for s in range(1, 25)]
        rng.shuffle(pkts)
        g = CommandGuard("go2", LIMITS)
        newest_applied = -1
        for pkt in pkts:
            out = g.on_packet(pkt, now=10.8, mono=10.8)
            if out.accepted and out.moving:
                assert pkt.seq > newest_applied and pkt.seq > max(
                    (p.seq for p in pkts[: pkts.index(pkt)]), default=-1)
                newest_applied = pkt.seq


def test_a_restarted_command_service_is_recognised_by_its_epoch() -> None:
    g = CommandGuard("go2", LIMITS)
    g.on_packet(_safe(900, 10.0, epoch=5), now=10.0, mono=10.0)
    assert g.on_packet(_safe(1, 10.1, epoch=6), now=10.1, mono=10.1).v == 0.3  # at once, no waiting for expiry
    assert g.on_packet(_safe(901, 10.2, epoch=5), now=10.2, mono=10.2).reason == "old_epoch"


# -- one clock -------------------------------------------------------------------------


def _estimator(offset: float, drift: float, rng: np.random.Generator, until: float) -> ClockOffsetEstimator:
    """Telemetry at 50 Hz up, command packets at 30 Hz down, delays 2-40 ms."""
    est = ClockOffsetEstimator(window_s=10.0, drift_bound=1e-4)
    robot = lambda t: offset + (1.0 + drift) * t  # noqa: E731
    for t in np.arange(0.0, until, 0.02):
        est.telemetry(robot(t), t + rng.uniform(0.002, 0.04))
    for t in np.arange(0.0, until, 1 / 30):
        est.echo(t, robot(t + rng.uniform(0.002, 0.04)), t + 0.1)
    return est


@pytest.mark.parametrize("offset", [0.02, -0.02, 0.3, -0.3, 2.0, -2.0])
@pytest.mark.parametrize("drift", [0.0, 5e-5, -5e-5])
def test_offset_bounds_contain_the_true_offset_and_large_offsets_hold(offset, drift) -> None:
    rng = np.random.default_rng(11)
    now = 20.0
    est = _estimator(offset, drift, rng, now)
    b = est.bounds(now)
    truth = offset + drift * now
    assert b is not None and b.low <= truth <= b.high
    assert b.error < 0.01  # the fastest messages each way
    cfg = ReachSettings()
    view = ClockView(t_state=offset + (1 + drift) * (now - 0.05), bounds=b, scene_shift=0.0)
    why = clock_reason(view, now, cfg)
    if abs(offset) > cfg.max_clock_offset_s:
        assert why is not None and why.startswith("clock_offset")
    else:
        assert why is None
        # No motion beyond the verified interval: the robot stops at its own clock's
        # t_state + T_valid, which on the server clock is never after verified_until.
        verified_until = now + 1.0
        expiry_robot = valid_until_robot(verified_until, now, b, cfg)
        t_server_of_expiry = (expiry_robot - offset) / (1.0 + drift)
        assert t_server_of_expiry <= verified_until + 1e-12


def test_without_a_command_echo_the_offset_is_unknown_and_the_robot_holds() -> None:
    est = ClockOffsetEstimator()
    est.telemetry(10.0, 10.01)
    assert est.bounds(10.02) is None
    view = ClockView(t_state=10.0, bounds=None, scene_shift=0.0)
    assert clock_reason(view, 10.02, ReachSettings()).startswith("clock_offset")


def test_a_clock_that_jumps_makes_the_bounds_cross_and_the_robot_hold() -> None:
    est = ClockOffsetEstimator(drift_bound=1e-4)
    est.telemetry(10.0, 10.005)  # θ ≥ −0.005
    est.echo(10.1, 9.5, 10.2)  # θ ≤ −0.6: contradicts, the clock stepped back
    assert est.bounds(10.2) is None
    est.echo(float("nan"), 9.5, 10.2)
    assert est.rejected == 1


def test_a_wrong_offset_bound_is_caught_by_the_check_the_test_relies_on() -> None:
    """Fault injection: with the lower bound taken too high (an optimistic estimate) the
    robot would run past verified_until, and the same arithmetic shows it."""
    from shared.clock_offset import OffsetBounds

    cfg = ReachSettings()
    true_offset = 0.02
    lying = OffsetBounds(low=0.05, high=0.06)
    expiry_robot = valid_until_robot(11.0, 10.0, lying, cfg)
    assert expiry_robot - true_offset > 11.0


# -- the ledger ------------------------------------------------------------------------

STOP = StopManoeuvre(decel=2.0, omega_decel=3.0, lag=0.15)
MODEL = {rid: RobotModel(robot_id=rid, config=RobotConfig(  # platform go2: its stop manoeuvre is STOP
    platform="go2", footprint_radius=0.3, v_max=0.6, omega_max=1.0, v_cruise=0.4, dv=0.05, domega=0.05,
    disturbance=(0.06, 0.05, 0.08))) for rid in ("go2", "svea")}


def _state(rid: str, x: float, y: float, th: float) -> SyncedRobotState:
    return SyncedRobotState(robot_id=rid, pose=Pose(x=x, y=y, theta=th, sigma_xy=0.01, sigma_theta=0.005),
                            v=0.0, omega=0.0, yaw_rate=0.0, mode="active",
                            streams=[StreamStamp(stream="odom", seq=1, stamp=10.0)])


def test_a_lost_hold_cannot_hide_a_command_from_the_next_robots_check() -> None:
    """go2 was approved to drive across svea's path; a HOLD for go2 follows and is lost
    (QoS 0): go2 may still be executing. The old reach service erased go2's command on
    any non-SAFE echo (and never saw the lost one); the ledger keeps it until it expires."""
    cfg = ReachSettings()
    states = {"go2": _state("go2", 0.0, 1.2, -math.pi / 2), "svea": _state("svea", -1.0, 0.0, 0.0)}
    ledger = CommandLedger({})
    ledger.approve("go2", (0.5, 0.0), until=11.5, cycle_id=1)
    # ... a HOLD for go2 is published and lost: nothing tells the ledger, by design.
    latency = {"go2": 0.05, "svea": 0.05}
    others = others_of("svea", committed_tubes_for(MODEL, states, {r: ledger.executing(r, 10.0) for r in MODEL},
                                                   now=10.0, latency=latency, cfg=cfg))
    spec = RobotReachSpec(robot_id="svea", footprint=Disc(0.3), v_max=0.6, omega_max=1.0, v_cruise=0.4,
                          dv=0.05, domega=0.05, x_radius=(0.03, 0.03, 0.02), current_input=(0.0, 0.0), stop=STOP)
    rc = ReachConfig(dt=0.1, steps=15, sets_in_centre_space=True)
    res = verify_robot((-1.0, 0.0, 0.0), spec, "PROCEED", (3.0, 0.0), compile_obstacles([]), None, others, rc,
                       t_now=10.0)
    assert all(c.reason in ("robot_intersection", "no_corridor") for c in res.certificates)
    assert any(c.reason == "robot_intersection" for c in res.certificates)
    # The old behaviour (the HOLD echo erased go2's command: go2 treated as standing) is
    # the injected fault: then svea's straight candidate crosses go2's path unchecked.
    erased = others_of("svea", committed_tubes_for(MODEL, states, {}, now=10.0, latency=latency, cfg=cfg))
    res_erased = verify_robot((-1.0, 0.0, 0.0), spec, "PROCEED", (3.0, 0.0), compile_obstacles([]), None,
                              erased, rc, t_now=10.0)
    assert sum(c.reason == "robot_intersection" for c in res_erased.certificates) < sum(
        c.reason == "robot_intersection" for c in res.certificates)


def test_a_robot_held_by_sync_is_a_set_that_grows_with_its_age_at_the_platforms_limits() -> None:
    """svea's telemetry stopped 2 s ago, its last state standing still at (-1, 0); svea's
    commands may have moved it at up to v_max since. go2 stands 1.3 m away: every
    candidate must meet svea's set. The fault injected is trusting the old state's
    measured input (v = 0, as for an admitted robot): then svea's set grows only by the
    tracking error and the disturbance and go2 gets candidates that ignore where svea can be."""
    cfg = ReachSettings()
    held = _state("svea", -1.0, 0.0, 0.0).model_copy(update={"held": "stale_input: newest svea/odom is 2.000s old"})
    go2 = _state("go2", 0.3, 0.0, math.pi / 2)
    latency = {"go2": 0.05, "svea": 2.0 + 0.05}
    spec = RobotReachSpec(robot_id="go2", footprint=Disc(0.3), v_max=0.6, omega_max=1.0, v_cruise=0.4,
                          dv=0.05, domega=0.05, x_radius=(0.03, 0.03, 0.02), current_input=(0.0, 0.0), stop=STOP)
    rc = ReachConfig(dt=0.1, steps=15, sets_in_centre_space=True)

    def verify(svea_state: SyncedRobotState):
        others = others_of("go2", committed_tubes_for(MODEL, {"go2": go2, "svea": svea_state}, {}, now=10.0,
                                                      latency=latency, cfg=cfg))
        return verify_robot((0.3, 0.0, math.pi / 2), spec, "PROCEED", (0.3, 3.0), compile_obstacles([]), None,
                            others, rc, t_now=10.0)

    res = verify(held)
    assert res.decision != "SAFE"
    assert all(c.reason == "robot_intersection" for c in res.certificates)
    trusted = verify(held.model_copy(update={"held": None}))
    assert sum(c.reason == "robot_intersection" for c in trusted.certificates) < len(trusted.certificates)


def test_the_ledger_forgets_only_on_expiry_or_the_robots_own_report() -> None:
    ledger = CommandLedger({})
    ledger.approve("go2", (0.4, 0.0), until=11.0, cycle_id=5)
    ledger.approve("go2", (0.3, 0.2), until=11.1, cycle_id=6)
    assert len(ledger.executing("go2", 10.5)) == 2
    ledger.applied("go2", 6)  # the robot applied cycle 6: it never applies cycle 5 again
    assert [e.cycle_id for e in ledger.executing("go2", 10.5)] == [6]
    assert ledger.executing("go2", 11.1) == []


# -- scene age -------------------------------------------------------------------------


def _dynamic_scene(observed_at: float):
    from contracts import (
        FrameRef,
        GeometricScene,
        InflationTerms,
        Obstacle,
        Polygon,
        RobotConstraints,
    )

    sq = Polygon(exterior=[(2.9, -0.1), (3.1, -0.1), (3.1, 0.1), (2.9, 0.1)])
    terms = InflationTerms(r_robot=0.3, r_loc=0.05, r_perc=0.1, r_delay=0.05, r_margin=0.05, r_motion=0.2)
    person = Obstacle(obstacle_id="p", label="person", source="perception", footprint=sq, dynamic=True,
                      confidence=0.9, observed_at=observed_at)
    rc = RobotConstraints(robot_id="svea", inflated={"p": sq}, terms={"p": terms}, corridor=None)
    frame = FrameRef(robot_id="go2", camera_id="front", seq=1, stamp=observed_at, width=640, height=480,
                     camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
    return GeometricScene(cycle_id=3, observed_at=observed_at, expires_at=observed_at + 1.5, frame=frame,
                          obstacles=[person], free_space=None, robots={"svea": rc, "go2": rc})


def test_scene_age_is_bounded_by_its_validity_and_the_inflation_covers_the_whole_tube() -> None:
    from contracts import Action, LatencyTrace, Proposal, SyncedPacket
    from services.reach.decide import CycleInputs, fail_closed_reason, sensor_stamp
    from services.reach.service import ReachService
    from services.settings import Settings
    from shared.clock_offset import OffsetBounds

    svc = ReachService(Settings())
    svc.gate.scene = _dynamic_scene(observed_at=9.0)  # on the go2's clock; valid until 10.5
    view = ClockView(t_state=9.95, bounds=OffsetBounds(-0.002, 0.003), scene_shift=0.003)
    packet = SyncedPacket(cycle_id=1, stamp=10.0, robots={}, frame=None, skew=0.0,
                          trace=LatencyTrace(marks={"sensor": 9.95}))
    sensor = sensor_stamp(view, packet)
    # T_total runs from the robot's state (issue 12): the scene's age is bounded by its
    # validity instead, where every set is inflated for its age.
    assert sensor == pytest.approx(9.95 - 0.003)
    d = Decision(cycle_id=1, robot_id="svea", stamp=10.6, sensor_stamp=sensor, label=DecisionLabel.PROCEED,
                 sigma=Sigma.SAFE, verdict=Verdict.SAFE, reason="verified", u_safe={"v": 0.3, "omega": 0.0},
                 verified_until=11.0, t_state=10.55, valid_until_robot=11.0)
    assert compose(d, now=10.61, seq=1, cfg=CommandSettings()).sigma is Sigma.SAFE
    # ... so no tube may end after the scene's expiry (mapped with the camera's offset):
    # 1.0 s of age + a 0.4 s tube fits the 1.5 s, a 0.6 s tube does not.
    state = SyncedRobotState(robot_id="svea", pose=Pose(x=0.0, y=0.0, theta=0.0), v=0.0, omega=0.0,
                             yaw_rate=0.0, mode="active", streams=[])
    inp = CycleInputs(cycle_id=1, now=10.0, sensor_stamp=sensor, state=state, scene=svc.gate.scene, scene_invalid=None,
                      proposal=Proposal(cycle_id=1, stamp=9.9, action=Action.PROCEED, backend="t"),
                      trace=LatencyTrace(), clock=None)
    assert fail_closed_reason(inp, svc.cfg, horizon_s=0.4) is None
    why = fail_closed_reason(inp, svc.cfg, horizon_s=0.6)
    assert why is not None and why.startswith("stale_scene")
    # Dynamic bands reach the end of the longest tube (execution + stop) this cycle.
    sets = svc.gate.robot_sets("svea", 10.0, steps=19, scene_shift=0.003)
    assert sets is not None and sets.obstacles.steps == 19
    # A scene from the future on the server clock (offset bound wrong) is refused, never clipped.
    with pytest.raises(ValueError, match="clock_offset"):
        svc.gate.forget_scene_sets()
        svc.gate.robot_sets("svea", 10.0, steps=19, scene_shift=-5.0)


def test_an_approved_robot_is_seen_by_the_next_robots_through_its_verified_tube() -> None:
    """After an approval the cycle reuses the robot's verified tube as its committed tube
    (its hull holds every ledger command and the new one, then the stop). When an older
    command outlives the new one (a clock step), that would end the hull too early: the
    committed tube is recomputed from the ledger instead."""
    cfg = ReachSettings()
    state = _state("go2", 0.0, 0.0, 0.0)
    model = MODEL["go2"]
    ledger = CommandLedger({})
    ledger.approve("go2", (0.3, 0.0), until=10.4, cycle_id=1)
    spec = reach_spec(model, state, initial_radius(state, model, 0.05, cfg), [e.u for e in ledger.executing("go2", 10.0)])
    planned = plan_candidates([((0.0, 0.0, 0.0), spec, "PROCEED", (3.0, 0.0))], reach_config(cfg), t_now=10.0)[0]
    result = evaluate_candidates(planned, compile_obstacles([]), None, [], reach_config(cfg))
    # No corridor: nothing is SAFE, so pick the straight candidate as if it were chosen.
    chosen = dataclasses.replace(result, chosen_index=len(planned.inputs) // 2)
    tube = planned.tubes.candidate(chosen.chosen_index)
    exec_end = float(tube.t1[tube.exec_steps - 1])
    ledger.approve("go2", tuple(planned.inputs[chosen.chosen_index]), until=exec_end, cycle_id=2)
    reused = committed_after_approval(chosen, ledger.executing("go2", 10.0), model, state, now=10.0,
                                      latency=0.05, cfg=cfg)
    assert len(reused) == 1 and reused[0].t1[-1] == math.inf
    np.testing.assert_array_equal(reused[0].pos_generators, tube.pos_generators)
    # An older command that outlives the new one: recomputed, and the tube then covers
    # executing it until its own expiry (a longer execution phase).
    ledger.approve("go2", (0.5, 0.0), until=exec_end + 0.5, cycle_id=0)
    entries = ledger.executing("go2", 10.0)
    outlived = committed_after_approval(chosen, entries, model, state, now=10.0, latency=0.05, cfg=cfg)
    expected = committed_tubes_for({"go2": model}, {"go2": state}, {"go2": entries}, now=10.0,
                                   latency={"go2": 0.05}, cfg=cfg)["go2"]
    np.testing.assert_array_equal(outlived[0].pos_centers, expected[0].pos_centers)
    assert outlived[0].exec_steps > tube.exec_steps


def test_the_gate_reads_a_robot_from_its_one_record() -> None:
    # The stop manoeuvre is the record's (platform default, or its own `stop`), in the
    # engine's terms; nothing else is copied out of the record.
    assert MODEL["go2"].stop == STOP
    own = RobotModel(robot_id="cart", config=RobotConfig(stop={"decel": 0.5, "omega_decel": 1.0, "lag_s": 0.3}))
    assert own.stop == StopManoeuvre(decel=0.5, omega_decel=1.0, lag=0.3)
    assert own.config.v_max == RobotConfig().v_max
