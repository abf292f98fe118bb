"""Behaviour of the whole chain, on the in-memory bus and on a real Mosquitto."""

from __future__ import annotations

from contracts import DecisionLabel, Sigma
from tests.pipeline.harness import lab_settings


async def test_robot_streams_pass_all_five_gates_and_each_robot_gets_its_own_command(make_stack):
    stack = await make_stack(lab_settings())
    await stack.wait_for(lambda: stack.safe_commands("go2") and stack.safe_commands("svea"), 30.0,
                         "a SAFE command for both robots")
    go2, svea = stack.safe_commands("go2")[-1], stack.safe_commands("svea")[-1]
    assert go2.robot_id == "go2" and svea.robot_id == "svea"
    assert go2.u_safe.v > 0 and svea.u_safe.v > 0
    assert go2.d in (DecisionLabel.PROCEED, DecisionLabel.TURN_LEFT, DecisionLabel.TURN_RIGHT)
    # The agents applied them: both robots moved toward their goals.
    await stack.wait_for(lambda: stack.robots["go2"].x > 0.1 and stack.robots["svea"].x > 0.1, 20.0,
                         "both robots moving forward")
    # Every stage left a measured mark on the way.
    stages = go2.trace.stage_durations()
    for stage in ("mqtt", "sync", "vlm", "geometry", "llm", "reach", "command", "total"):
        assert stage in stages, stage
        assert stages[stage] >= 0.0
    assert all(c.sigma is Sigma.SAFE or c.u_safe.v == 0.0 for c in stack.commands["go2"])
