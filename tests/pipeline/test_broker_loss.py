"""Robots stop on their own when the broker dies, and the pipeline resumes after it."""

from __future__ import annotations

import asyncio

import pytest

from tests.pipeline.harness import Stack, lab_settings

pytestmark = pytest.mark.mqtt


async def test_killing_the_broker_stops_both_robots_within_t_valid_and_the_pipeline_resumes(broker):
    stack = Stack(lab_settings(), bus_kind="mqtt", broker_url=broker.url)
    await stack.start()
    try:
        await stack.wait_for(lambda: stack.moved("go2") and stack.moved("svea"), 15.0, "both robots moving")
        # The monitor is a subscriber like the agents: wait until it has seen the SAFE
        # commands the robots apply (they may reach an agent first).
        await stack.wait_for(lambda: stack.robots["go2"].v > 0 and stack.robots["svea"].v > 0
                             and bool(stack.safe_commands("go2")) and bool(stack.safe_commands("svea")), 15.0,
                             "both robots applying a SAFE command")
        t_valid = max(c.T_valid for rid in ("go2", "svea") for c in stack.safe_commands(rid)[-5:])
        killed = stack.clock.now()
        broker.stop()
        await stack.wait_for(lambda: stack.robots["go2"].v == 0.0 and stack.robots["svea"].v == 0.0,
                             t_valid + 1.0, "both robots at zero velocity")
        # When each agent applied zero (its own record: this test's polling loop shares
        # the loaded cores with the services and may look late).
        zero_at = {rid: min(e.t for e in stack.agents[rid].log or [] if e.t >= killed and (e.v, e.omega) == (0.0, 0.0))
                   for rid in ("go2", "svea")}
        stopped_after = max(zero_at.values()) - killed
        # The watchdog runs at 20 Hz: stopped no later than T_valid (+ one watchdog tick).
        assert stopped_after <= t_valid + 0.1, (zero_at, killed, t_valid)
        for rid in ("go2", "svea"):
            assert stack.agents[rid].reason in ("command_expired",) or stack.agents[rid].reason.startswith("directive")
        await asyncio.sleep(0.5)
        n_before = {rid: len(stack.safe_commands(rid)) for rid in ("go2", "svea")}
        broker.start()
        await stack.wait_for(
            lambda: all(len(stack.safe_commands(r)) > n_before[r] for r in ("go2", "svea")), 20.0,
            "fresh SAFE commands after the broker restarted")
        await stack.wait_for(lambda: stack.robots["go2"].v > 0 and stack.robots["svea"].v > 0, 15.0,
                             "both robots moving again")
    finally:
        await stack.stop()
