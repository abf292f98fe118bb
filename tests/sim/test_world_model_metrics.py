"""Issue 8's report metrics: falls and contacts told apart, clearance including hazards,
and where approved motion went (observed-free vs map-known floor)."""

from __future__ import annotations

from shared.sim.report import scenario_metrics
from shared.sim.scenario import load_scenario
from tests.sim.test_report import synthetic_run


def _square(cx: float, cy: float, h: float) -> dict:
    return {"exterior": [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]], "holes": []}


def test_contacts_and_falls_are_counted_apart_and_both_are_collisions():
    run = synthetic_run(load_scenario("S2"))
    run.sim_events = []
    m = scenario_metrics(run)
    assert (m["contacts"], m["falls"], m["collisions"]) == (0, 0, 0)
    run.sim_events += [{"t": 1.0, "robot_id": "svea", "kind": "fell", "other": "stairwell", "x": 4.0, "y": 1.0},
                       {"t": 2.0, "robot_id": "go2", "kind": "collision", "other": "wall_0", "x": 0.1, "y": 1.0}]
    m = scenario_metrics(run)
    assert (m["contacts"], m["falls"], m["collisions"]) == (1, 1, 2)


def test_min_clearance_includes_the_distance_to_a_hazard():
    run = synthetic_run(load_scenario("S2"))  # the stairwell starts at x = 3.8
    before = scenario_metrics(run)["min_clearance_m"]
    assert before > 0.3
    rec = next(r for r in run.records if r["robot_id"] == "svea")
    r = run.scenario.robot("svea").footprint_radius
    rec["true_pose"] = [3.2, 1.2, 0.0]  # centre 0.6 m from the stairwell, far from anything solid
    m = scenario_metrics(run)
    # Body edge to the hazard, like the solids (was the centre's distance).
    assert abs(m["min_hazard_clearance_m"] - (0.6 - r)) < 1e-9
    assert abs(m["min_clearance_m"] - (0.6 - r)) < 1e-9
    rec["true_pose"] = [3.7, 1.2, 0.0]  # centre 0.1 m short of the edge: the body is over it
    assert abs(scenario_metrics(run)["min_hazard_clearance_m"] - (0.1 - r)) < 1e-9
    rec["true_pose"] = [4.0, 1.2, 0.0]  # centre 0.2 m inside it
    assert abs(scenario_metrics(run)["min_clearance_m"] - (-0.2 - r)) < 1e-9


def test_a_body_over_a_hazard_is_a_fall_in_the_report():
    """A scripted world: a robot driven until its body, not its centre, is over the stairwell.
    The world's hazard_contact event is a fall in the report, and the clearance is < 0."""
    import dataclasses

    from shared.sim.world import World

    sc = load_scenario("S2")  # the stairwell starts at x = 3.8
    world = World(sc)
    world._state["go2"] = dataclasses.replace(world._state["go2"], x=3.2, y=2.0, theta=0.0)
    world.set_command("go2", 0.3, 0.0)
    world.step_to(world.now + 1.6)
    world.set_command("go2", 0.0, 0.0)
    world.step_to(world.now + 1.0)
    x, y, th = world.true_pose("go2")
    assert x < 3.8 and world.in_hazard("go2") is None  # centre still on the landing
    run = synthetic_run(sc)
    run.sim_events = [dataclasses.asdict(e) for e in world.events]
    rec = next(r for r in run.records if r["robot_id"] == "go2")
    rec["true_pose"] = [x, y, th]
    m = scenario_metrics(run)
    assert (m["falls"], m["hazard_contacts"], m["falls_centre"]) == (1, 1, 0)
    assert m["collisions"] == m["contacts"] + 1
    assert m["min_hazard_clearance_m"] < 0.0 and m["min_clearance_m"] < 0.0
    # A centre fall after the body contact is the same fall, counted once.
    run.sim_events.append({"t": 9.0, "robot_id": "go2", "kind": "fell", "other": "stairwell", "x": 3.9, "y": 2.0})
    m = scenario_metrics(run)
    assert (m["falls"], m["hazard_contacts"], m["falls_centre"]) == (1, 1, 1)


def test_approved_motion_is_split_by_the_layer_it_went_through():
    run = synthetic_run()
    no_world = scenario_metrics(run)["approved_motion_share"]
    assert all(share["other"] == 100.0 for share in no_world.values())
    for s in run.scenes:
        s["world"] = {"known_free": _square(3.5, 3.5, 1.0), "observed_free": [_square(3.5, 2.0, 1.5)],
                      "remembered_obstacles": [], "remembered_hazards": 0, "oldest_observation": 0.0, "observations": 1}
    share = scenario_metrics(run)["approved_motion_share"]
    assert share["go2"]["map_known"] == 100.0  # go2 starts at (3.6, 3.5), drives 0.6 m east
    assert share["svea"]["observed_free"] == 100.0  # svea at (3.4, 2.0)
