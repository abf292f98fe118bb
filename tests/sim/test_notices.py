"""The sentences below the table: each outcome a reader must not miss is said in words."""

from __future__ import annotations

from shared.sim.notices import run_notices
from shared.sim.run import Run
from shared.sim.runner import sim_settings
from shared.sim.scenario import load_scenario


def _run(goal_reached: dict[str, float | None]) -> Run:
    s1 = load_scenario("S1")
    records = [{"cycle": k, "robot_id": rid, "truth": {"goal_distance": 5.0 - 0.1 * k}}
               for k in range(30) for rid in goal_reached]
    return Run(scenario=s1, settings=sim_settings(s1), records=records, goal_reached=goal_reached)


def test_a_clean_run_has_nothing_to_say() -> None:
    assert run_notices([_run({"go2": 3.0, "svea": 4.0})], {"S1": {"soundness_violations": 0}}) == []


def test_a_robot_short_of_its_goal_is_named_with_its_distance() -> None:
    notes = run_notices([_run({"go2": 3.0, "svea": None})], {"S1": {}})
    assert notes == ["S1: svea did not reach its goal in 1.0 s simulated, 5.0 m away at the start; closest 2.1 m."]


def test_an_injected_soundness_violation_and_a_collision_are_reported() -> None:
    metrics = {"S1": {"soundness_violations": 3, "soundness_checked": 120, "soundness_max_excess_m": 0.042,
                      "collision_events": [{"robot_id": "go2", "kind": "collision", "other": "chair", "t": 4.25,
                                            "x": 2.0, "y": 1.5},
                                           {"robot_id": "svea", "kind": "fell", "other": "stairwell", "t": 6.0,
                                            "x": 8.0, "y": 0.5}]}}
    notes = run_notices([_run({"go2": 3.0})], metrics)
    assert notes[0].startswith("S1: SOUNDNESS VIOLATION - a robot's true position left the verified tube")
    assert "3 time(s) of 120 checks, worst 0.042 m outside" in notes[0]
    assert notes[1] == "S1: go2 collided with chair at t = 4.2 s (2.0, 1.5)."
    assert notes[2] == "S1: svea fell into stairwell at t = 6.0 s (8.0, 0.5)."
