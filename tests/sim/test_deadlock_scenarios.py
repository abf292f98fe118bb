"""Issue 12's deadlock scenarios: two robots swapping rooms through a 1.4 m doorway (D1),
two robots head-on in a 2.5 m corridor (D2), three seeds each.

Every robot reaches its goal with no contact, no fall and no full-horizon soundness
violation: one robot yields (waits clear or backs off, every motion verified by the gate)
and the other passes. The same scenarios with a proposer that never yields (the
optimistic one: PROCEED for everyone, as the old rule reasoner was between robots) end
with both robots waiting for each other: the goal check is evidence because it fails
there. Long runs (70 s and 100 s simulated): marked slow.
"""

from __future__ import annotations

import asyncio

import pytest

from shared.sim.report import scenario_metrics
from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import DEADLOCK_SCENARIOS, load_scenario

# Simulations on the simulated clock only (no wall-clock bound): `make test` runs
# these on every core.
pytestmark = pytest.mark.sim_clock


def _run(name: str, *, seed: int, reasoner: str = "rules", seconds: float | None = None):
    sc = load_scenario(name).model_copy(update={"seed": seed})
    cycles = None if seconds is None else int(seconds * sc.rate_hz)
    run = asyncio.run(run_scenario(sc, settings=sim_settings(sc, reasoner=reasoner), cycles=cycles, keep_frames=0))
    return run, scenario_metrics(run)


_CASES = [(name, seed) for name in DEADLOCK_SCENARIOS for seed in (1, 2, 3)]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), _CASES)
def test_every_robot_reaches_its_goal_without_contact(name, seed):
    run, m = _run(name, seed=seed)
    assert m["goal_reached"] == {"go2": True, "svea": True}, m["stalls"]
    assert m["contacts"] == 0 and m["falls"] == 0, run.sim_events
    assert m["soundness_violations"] == 0 and m["horizon_soundness"]["violations"] == 0
    yields = [r for r in run.records if r["decision"] and r["decision"].get("proposal") == "YIELD"]
    assert yields, "nobody yielded"


@pytest.mark.slow
@pytest.mark.parametrize("name", DEADLOCK_SCENARIOS)
def test_without_yielding_the_two_robots_wait_for_each_other(name):
    _, m = _run(name, seed=1, reasoner="optimistic", seconds=30.0)
    assert m["goal_reached"] == {"go2": False, "svea": False}
    assert sorted(m["stalled_robots"]) == ["go2", "svea"]
    assert m["contacts"] == 0
