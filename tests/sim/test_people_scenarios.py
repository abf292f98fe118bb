"""Issue 12's scenario with people: a person pacing 4.5-5 m from the robots' way (P1).

Before issue 12 the person's inflation (1.5 m/s over a 1.5 s tube plus the scene's age,
and the perception terms at 5 m) reached both lanes and froze both robots. With the
verified stop (the execution phase is the command's validity, then the stop) every robot
reaches its goal in every seed, with no contact while moving, no fall, and no step of a
re-executed command outside its tube.
"""

from __future__ import annotations

import asyncio

import pytest

from shared.sim.report import scenario_metrics
from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import load_scenario

# Simulations on the simulated clock only (no wall-clock bound): `make test` runs
# these on every core.
pytestmark = pytest.mark.sim_clock


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_person_pacing_beside_the_way_lets_every_robot_reach_its_goal(seed: int) -> None:
    sc = load_scenario("P1").model_copy(update={"seed": seed})
    run = asyncio.run(run_scenario(sc, settings=sim_settings(sc), keep_frames=0))
    m = scenario_metrics(run)
    assert all(m["goal_reached"].values()), m["goal_reached"]
    assert m["contacts_moving"] == 0 and m["falls"] == 0, run.sim_events
    assert m["horizon_soundness"]["violations"] == 0
    assert m["dynamic_detections"] > 0, "the person was never seen: the scenario tests nothing"
