"""The paper's scenarios against the real services in simulated time (short runs).

What a researcher checks first: robots reach goals without collisions (S1), nothing is
approved into the stairwell and η_obs never rejects there (S2; with the rule reasoner the
REPLAN proposals withhold before the gate runs: tests/sim/test_evidence.py runs S2 and S4
with the optimistic proposer so that the gate decides), no pedestrian is
hit and decisions do not chatter (S3, S4), no true pose ever leaves the tube of the
command being executed, and a seed reproduces a run to the decision.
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


def _run(name: str, seconds: float | None = None, seed: int | None = None):
    sc = load_scenario(name)
    if seed is not None:
        sc = sc.model_copy(update={"seed": seed})
    cycles = None if seconds is None else int(seconds * sc.rate_hz)
    run = asyncio.run(run_scenario(sc, settings=sim_settings(sc), cycles=cycles, keep_frames=0))
    return run, scenario_metrics(run)


@pytest.mark.slow
def test_s1_both_robots_reach_the_goal_without_collision():
    _, m = _run("S1")
    assert m["goal_reached"] == {"go2": True, "svea": True}
    assert m["collisions"] == 0
    assert m["soundness_violations"] == 0 and m["soundness_checked"] > 100
    hs = m["horizon_soundness"]
    assert hs["violations"] == 0 and all(c > 1000 for c in hs["per_step"]["checks"])
    assert m["approved_pct"] > 10.0 and m["approved_translating"] > m["approved_turning_in_place"]


def test_s2_nothing_is_approved_toward_the_stairwell_and_no_obstacle_is_invented():
    run, m = _run("S2", seconds=6.0)
    assert m["approved_toward_hazard"] == 0
    assert m["moving_cycles_in_hazard"] == 0
    obstacle_stops = [r for r in run.records if r["decision"] and r["decision"]["reason"] == "obstacle_intersection"]
    assert obstacle_stops == []  # η_obs is never what rejects: there is no obstacle
    assert m["soundness_violations"] == 0


@pytest.mark.parametrize("name", ["S3", "S4"])
def test_pedestrian_scenarios_hit_nobody_and_do_not_chatter(name):
    run, m = _run(name, seconds=8.0)
    assert not [e for e in run.sim_events if e["other"].startswith("p")], run.sim_events
    assert m["collisions"] == 0
    assert m["switching_rate_hz"] <= 1.0
    assert m["soundness_violations"] == 0


@pytest.mark.slow
def test_s3_switches_no_more_than_the_paper_and_keeps_its_approvals_without_contact():
    # Issue 12: S3 switched its issued label 0.82 times per robot per second (the paper:
    # 0.476): the SVEA steered beside the Go2 that waited for the person, with no room to
    # pass, and stood in its way when it was released; the Go2's hold flipped between
    # STOP and REPLAN; every release waited out the dwell.
    _, m = _run("S3")
    assert m["switching_rate_hz"] <= 0.476, m["switching_rate_hz"]
    assert m["approved_translating_pct"] >= 48.0, m["approved_translating_pct"]
    assert m["contacts_moving"] == 0 and m["falls"] == 0 and m["collisions"] == 0
    hs, mates, bands = m["horizon_soundness"], m["committed_soundness"], m["people_bands"]
    assert hs["violations"] == 0 and hs["checks"] > 10_000
    assert mates["violations"] == 0 and bands["violations"] == 0


def test_a_seed_reproduces_the_run_to_the_decision():
    def decisions(run):
        return [(r["cycle"], r["robot_id"], r["decision"] and (r["decision"]["label"], r["decision"]["u_safe"]["v"],
                                                               r["decision"]["u_safe"]["omega"]))
                for r in run.records]

    a, _ = _run("S3", seconds=3.0, seed=11)
    b, _ = _run("S3", seconds=3.0, seed=11)
    assert decisions(a) == decisions(b)
    assert any(d for _, _, d in decisions(a))
    # The full-horizon rollouts draw from their own seeded generators: reproducible too.
    assert a.horizon_rows == b.horizon_rows and a.horizon["checks"] > 0
