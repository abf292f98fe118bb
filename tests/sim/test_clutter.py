"""Issue 12's clutter scenario C1: ten pieces of unmapped furniture in two rows, 2.4 m lanes.

Seen from the start, the far furniture is inflated by its range (the perception term
grows with it) until it closes every lane, so no candidate path reaches either goal and
the robots used to wait (REPLAN) for the whole run. Now, when perceived furniture alone
closes the way, each robot gets a path to the free point nearest its goal
(`geometry.conversion.progress_min_gain_m`), and the gate verifies every motion along it.
Both robots get nearer their goals; neither reaches it (README: the near furniture's
footprints, placed from box corners seen at an angle, close the middle lane). Switched
off, the SVEA stays within a metre of its start: the check can fail. Slow (two 16 s runs).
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


def _run(*, progress: bool):
    sc = load_scenario("C1")
    settings = sim_settings(sc)
    if not progress:
        conv = settings.geometry.conversion.model_copy(update={"progress_min_gain_m": None})
        settings = settings.model_copy(update={"geometry": settings.geometry.model_copy(update={"conversion": conv})})
    run = asyncio.run(run_scenario(sc, settings=settings, cycles=int(16 * sc.rate_hz), keep_frames=0))
    gained = {}
    for rid in ("go2", "svea"):
        dist = [r["truth"]["goal_distance"] for r in run.records if r["robot_id"] == rid]
        gained[rid] = dist[0] - min(dist)
    return run, scenario_metrics(run), gained


@pytest.mark.slow
def test_with_furniture_closing_the_lanes_far_ahead_both_robots_still_get_nearer_their_goals():
    run, m, gained = _run(progress=True)
    assert gained["svea"] > 3.0 and gained["go2"] > 0.5, gained
    assert m["contacts"] == 0 and m["falls"] == 0, run.sim_events
    assert m["soundness_violations"] == 0 and m["horizon_soundness"]["violations"] == 0
    _, m_off, gained_off = _run(progress=False)
    assert gained_off["svea"] < 1.0 and gained_off["go2"] < 0.2, gained_off
