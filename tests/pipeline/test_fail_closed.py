"""Every gate failure ends in an explicit HOLD with its reason, and no motion."""

from __future__ import annotations

import asyncio

from contracts import CommandPacket, DecisionLabel, Sigma
from contracts import topics as T
from tests.pipeline.harness import lab_settings


def _no_motion(stack, robot_id: str) -> bool:
    return not stack.safe_commands(robot_id) and not stack.moved(robot_id)


def _tamper(stack, robot_id: str, change) -> None:
    """Fault injection on a robot's own publishing: `change(topic, message)` returns the
    message to publish instead, or None to drop it."""
    ctx = stack.agents[robot_id].ctx
    publish = ctx.publish

    async def tampered(topic, message, **kw):
        message = change(topic, message)
        return True if message is None else await publish(topic, message, **kw)

    ctx.publish = tampered


async def test_a_robot_whose_odometry_stops_is_held_alone_with_reason_stale_input(make_stack):
    # The old sync gate held the whole team for one late stream; now only its robot holds,
    # and the team mate is decided against it as a set that grows with its age.
    stack = await make_stack(lab_settings())
    await stack.wait_for(lambda: stack.safe_commands("go2") and stack.safe_commands("svea"), 30.0,
                         "SAFE commands for both robots")
    _tamper(stack, "svea", lambda topic, m: None if topic == T.odom("svea") else m)
    t_stop = stack.clock.now()
    late = t_stop + 0.6  # max_age 0.25 s, a cycle, delivery
    await stack.wait_for(lambda: any(c.reason == "sync:stale_input" for c in stack.commands["svea"]), 5.0,
                         "HOLD sync:stale_input for svea")
    # go2 goes on being decided (on a loaded machine the cycle rate drops: count, not time).
    await stack.wait_for(lambda: len([d for d in stack.decisions["go2"] if d.stamp > late]) >= 6, 20.0,
                         "decisions for go2 after svea's odometry stopped")
    assert not [c for c in stack.safe_commands("svea") if c.t_k > late]
    held = [d for d in stack.decisions["svea"] if d.stamp > late]
    assert held and all(d.label is DecisionLabel.HOLD and d.reason.startswith("sync:stale_input: newest svea/odom")
                        for d in held)
    mate = [d for d in stack.decisions["go2"] if d.stamp > late]
    assert len(mate) > 5 and not any(d.reason.startswith(("sync:", "robot_unplaced")) for d in mate)
    # Nor is go2 held for the scene: the event naming svea holds svea only. (Before, the
    # reach gate took each such event, one a cycle, as invalidating the scene for the
    # team: every go2 decision was `scene_invalid:stale_input` while svea was silent.) A
    # loaded machine may delay go2's streams too (a team or frame failure, which does
    # invalidate the scene until a newer one): wait for a decision on the scene, not none.
    await stack.wait_for(lambda: any(not d.reason.startswith("scene_invalid") for d in stack.decisions["go2"]
                                     if d.stamp > late), 20.0, "a go2 decision not held for the scene")
    events = [e for e in stack.events if e.stage == "sync" and e.reason == "stale_input" and e.stamp > late]
    # svea alone; the whole team only in a cycle where go2's streams were late too (a
    # loaded machine): then no robot is admitted and no packet is published.
    assert any(e.robots == ["svea"] for e in events) and all(e.robots in (["svea"], []) for e in events)


async def test_streams_of_one_robot_further_apart_than_epsilon_hold_it_with_reason_sync_violation(make_stack):
    # svea's IMU lags its odometry by 0.12 s: fresh enough (< max_age) but its own state
    # violates ε_t = 0.05 s (paper eq. 2). Only svea holds. Two samples per stream: with
    # the default history the gate would pair the IMU with odometry from 0.12 s ago.
    stack = await make_stack(lab_settings(sync={"buffer": 2}))
    _tamper(stack, "svea", lambda topic, m: m.model_copy(update={"stamp": m.stamp - 0.12})
            if topic == T.imu("svea") else m)
    t_lag = stack.clock.now()
    await stack.wait_for(lambda: any(c.reason == "sync:sync_violation" for c in stack.commands["svea"]), 5.0,
                         "HOLD sync:sync_violation")
    await asyncio.sleep(0.5)
    assert not [c for c in stack.safe_commands("svea") if c.t_k > t_lag + 0.3]
    violation = next(e for e in stack.events if e.reason == "sync_violation")
    assert "ε" in violation.detail and violation.robots == ["svea"]
    assert not any(d.reason.startswith("sync:") for d in stack.decisions["go2"])


async def test_skew_between_robots_no_longer_holds_the_team(make_stack):
    # The SVEA's clock runs 0.12 s behind: the old gate refused every packet
    # (`sync_violation` between robots). Each robot is now admitted on its own streams,
    # and its state's age enters its sets (reach gate): both robots are decided and move.
    # max_age 0.6 s: the skew (0.12 s) stays far inside it even when a loaded machine
    # delays telemetry by a few tenths (then svea, 0.12 s older, went stale first).
    stack = await make_stack(lab_settings(sync={"max_age": 0.6}), clock_offsets={"svea": -0.12})
    await stack.wait_for(lambda: stack.safe_commands("go2") and stack.safe_commands("svea"), 30.0,
                         "SAFE commands for both robots")
    # (A frame may still be refused for the camera robot's own streams on a loaded machine.)
    assert not any(e.reason == "sync_violation" and "svea/" in e.detail for e in stack.events)


async def test_vlm_output_failing_the_schema_holds_and_never_reaches_geometry(make_stack):
    bad = {"objects": [{"label": "person", "box": [300, 200, 100, 400], "confidence": 0.9}]}  # u_min > u_max
    stack = await make_stack(lab_settings(), scene_outputs=[bad, "{not json"])
    await stack.wait_for(lambda: {e.reason for e in stack.events if e.stage == "scene"} >= {"schema_invalid",
                                                                                          "malformed_json"},
                         5.0, "both scene refusals")
    await stack.wait_for(lambda: any(c.reason == "scene:schema_invalid" for c in stack.commands["svea"]), 5.0,
                         "HOLD scene:schema_invalid reaching the SVEA too")
    await asyncio.sleep(0.3)
    for rid in ("go2", "svea"):
        assert _no_motion(stack, rid)
    geometry = next(c for c in stack.ctxs if c.name == "geometry")
    assert geometry.counters.get("published.pipeline.geometry", 0) == 0


async def test_agent_refuses_a_command_older_than_t_valid(make_stack):
    stack = await make_stack(lab_settings(), services=())
    now = stack.clock.now()
    old = CommandPacket(robot_id="svea", seq=99, cycle_id=1, t_k=now - 2.0, t_state=now - 2.0, T_valid=1.5,
                        u_safe={"v": 0.3, "omega": 0.0}, d=DecisionLabel.PROCEED, sigma=Sigma.SAFE,
                        reason="verified")
    await stack.monitor.publish(T.command("svea"), old.to_bytes())
    agent = stack.agents["svea"]
    await stack.wait_for(lambda: agent.ctx.counters.get("rejected.stale_command", 0) >= 1, 5.0,
                         "agent refusing the stale command")
    assert not stack.moved("svea")
    fresh = old.model_copy(update={"seq": 100, "t_k": stack.clock.now(), "t_state": stack.clock.now()})
    await stack.monitor.publish(T.command("svea"), fresh.to_bytes())
    await stack.wait_for(lambda: stack.moved("svea"), 5.0, "agent applying the fresh command")
