"""Every gate failure ends in an explicit HOLD with its reason, and no motion."""

from __future__ import annotations

import asyncio

from contracts import ZERO_VELOCITY, CommandPacket, DecisionLabel, Sigma
from contracts import topics as T
from tests.pipeline.harness import lab_settings


def _no_motion(stack, robot_id: str) -> bool:
    return not stack.safe_commands(robot_id) and not stack.moved(robot_id)


async def test_stale_robot_packets_hold_every_robot_with_reason_stale_input(make_stack):
    # The SVEA's clock runs 0.6 s behind: each of its packets is older than max_age on arrival.
    stack = await make_stack(lab_settings(), clock_offsets={"svea": -0.6})
    await stack.wait_for(lambda: any(c.reason == "sync:stale_input" for c in stack.commands["svea"]), 5.0,
                         "HOLD sync:stale_input for svea")
    await asyncio.sleep(0.5)
    for rid in ("go2", "svea"):
        assert stack.commands[rid], rid
        assert all(c.sigma is Sigma.UNSAFE and c.u_safe == ZERO_VELOCITY for c in stack.commands[rid])
        assert any(c.d is DecisionLabel.HOLD and c.reason == "sync:stale_input" for c in stack.commands[rid])
        assert _no_motion(stack, rid)
    assert any(e.stage == "sync" and e.reason == "stale_input" for e in stack.events)


async def test_streams_further_apart_than_epsilon_hold_with_reason_sync_violation(make_stack):
    # 0.12 s of skew is fresh enough (< max_age) but violates ε_t = 0.05 s (paper eq. 2).
    stack = await make_stack(lab_settings(), clock_offsets={"svea": -0.12})
    await stack.wait_for(lambda: any(c.reason == "sync:sync_violation" for c in stack.commands["go2"]), 5.0,
                         "HOLD sync:sync_violation")
    await asyncio.sleep(0.5)
    for rid in ("go2", "svea"):
        assert _no_motion(stack, rid)
    violation = next(e for e in stack.events if e.reason == "sync_violation")
    assert "ε" in violation.detail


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
