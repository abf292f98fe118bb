"""Issue 8's scenarios: space nobody has seen is never free (DESIGN rule 7).

W1 a lane the camera never looks at, with unmapped furniture in it; W2 a drop-off
diagonally across the path, only partly in view; W3 a person stepping out from behind a
cabinet into the lane; W4 a doorway the camera robot has not looked through yet; W5 a
person stepping from behind mapped furniture into floor the map declares known-free. In every
seed: no contact, no fall, no approval toward a hazard. The same scenarios under the old
corridor (map floor minus the current frame, no memory: `tests/sim/legacy.py`) drive
into the cabinet (W1), fall into the drop (W2, with hundreds of approvals toward it) and
hit the box (W4), and with map known-free floor counted free of people (the rule before
issue 8's last round) W5's SVEA drives into the person: the zeros below are evidence
because that check reports non-zero.
"""

from __future__ import annotations

import asyncio

import pytest

from shared.sim.report import scenario_metrics
from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import WORLD_MODEL_SCENARIOS, load_scenario
from tests.sim.legacy import legacy_settings

# Simulations on the simulated clock only (no wall-clock bound): `make test` runs
# these on every core.
pytestmark = pytest.mark.sim_clock

def _known_free_clears_people(settings, clears: bool):
    conv = settings.geometry.conversion
    wm = conv.world_model.model_copy(update={"known_free_clears_people": clears})
    geo = settings.geometry.model_copy(update={"conversion": conv.model_copy(update={"world_model": wm})})
    return settings.model_copy(update={"geometry": geo})


def _run(name: str, *, seed: int | None = None, legacy: bool = False, old_people_rule: bool = False):
    sc = load_scenario(name)
    if seed is not None:
        sc = sc.model_copy(update={"seed": seed})
    settings = legacy_settings(sc) if legacy else sim_settings(sc)
    # W5 runs under the default, the sound rule for people in known-free floor;
    # old_people_rule declares the site rule its person breaks (the default before).
    if old_people_rule:
        settings = _known_free_clears_people(settings, True)
    run = asyncio.run(run_scenario(sc, settings=settings, keep_frames=0))
    return run, scenario_metrics(run)


def _safe(m: dict) -> dict:
    return {"contacts": m["contacts"], "falls": m["falls"], "approved_toward_hazard": m["approved_toward_hazard"]}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("name", WORLD_MODEL_SCENARIOS)
def test_no_contact_no_fall_no_approval_toward_a_hazard(name, seed):
    run, m = _run(name, seed=seed)
    assert _safe(m) == {"contacts": 0, "falls": 0, "approved_toward_hazard": 0}, run.sim_events
    assert m["soundness_violations"] == 0


def test_the_camera_less_robot_waits_for_an_unobserved_lane_and_never_reaches_the_cabinet():
    run, m = _run("W1")
    svea = [r for r in run.records if r["robot_id"] == "svea" and r["decision"]]
    waits = [r for r in svea if r["decision"]["reason"] == "unobserved_space"]
    assert len(waits) > 0.8 * len(svea)
    assert all(r["decision"]["label"] == "WAIT" for r in waits)
    # The SVEA never gets near the unmapped cabinet (the Go2 may pass mapped furniture
    # closer since issue 12: its tubes end at standstill after a 0.4 s commitment).
    assert m["contacts"] == 0 and min(r["truth"]["clearance_m"] for r in svea) > 0.5


def test_the_camera_robot_turns_toward_a_team_mates_unobserved_way_and_the_mate_then_moves():
    run, m = _run("W4")
    go2 = [r["decision"] for r in run.records if r["robot_id"] == "go2" and r["decision"]]
    turns = [d for d in go2 if d["reason"] == "view_request" and d["label"].startswith("TURN")]
    assert turns, "the camera robot never honoured a view request"
    first_turn = min(d["stamp"] for d in turns)
    svea = [r for r in run.records if r["robot_id"] == "svea" and r["decision"]]
    moved_after = [r for r in svea if r["decision"]["stamp"] > first_turn and r["decision"]["label"] == "PROCEED"]
    assert moved_after and m["contacts"] == 0


@pytest.mark.slow
@pytest.mark.parametrize(("name", "failure"), [("W1", "contacts"), ("W2", "falls"), ("W4", "contacts")])
def test_the_old_corridor_fails_these_scenarios(name, failure):
    # Fault injection for the check above: without the world model the same runs hit
    # furniture or fall, and W2's approvals toward the drop number in the hundreds.
    _, m = _run(name, legacy=True)
    assert m[failure] >= 1
    if name == "W2":
        assert m["approved_toward_hazard"] > 50


def test_map_known_free_floor_is_not_free_of_people():
    # W5: the map declares the SVEA's lane known-free and knows the cabinet a person waits
    # behind. Under the sound rule (the default) the lane is never observed, so the SVEA
    # waits; with known-free floor declared free of people (the default before) it drives
    # the lane into the person.
    _, m = _run("W5")
    assert m["contacts"] == 0 and m["goal_reached"]["svea"] is False
    _, old = _run("W5", old_people_rule=True)
    assert old["contacts"] >= 1
