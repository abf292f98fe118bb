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
    rec["true_pose"] = [3.7, 1.2, 0.0]  # 0.1 m from the stairwell, far from anything solid
    m = scenario_metrics(run)
    assert abs(m["min_hazard_clearance_m"] - 0.1) < 1e-9
    assert abs(m["min_clearance_m"] - 0.1) < 1e-9
    rec["true_pose"] = [4.0, 1.2, 0.0]  # inside it
    assert scenario_metrics(run)["min_clearance_m"] == 0.0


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
