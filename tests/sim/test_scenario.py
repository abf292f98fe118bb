from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from shared.sim import PAPER_CYCLES, ScenarioError, load_scenario, parse_scenario
from shared.sim.scenario import SCENARIO_DIR


@pytest.mark.parametrize("name", ["S1", "S2", "S3", "S4"])
def test_bundled_scenarios_load_with_paper_cycle_counts(name: str) -> None:
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.cycles == PAPER_CYCLES[name]
    assert sc.rate_hz == 30
    assert sum(r.camera for r in sc.robots) == 1
    assert {r.platform for r in sc.robots} == {"go2", "svea"}
    assert sc.goal_door is not None and sc.goal_door.open


def test_lowercase_name_and_path_both_load(tmp_path: Path) -> None:
    assert load_scenario("s2").name == "S2"
    p = tmp_path / "mine.yaml"
    p.write_text((SCENARIO_DIR / "S1.yaml").read_text())
    assert load_scenario(p).name == "S1"


def test_s2_stairwell_is_a_hazard_between_robots_and_goal_not_an_obstacle() -> None:
    sc = load_scenario("S2")
    (hz,) = sc.hazards
    xs = [x for x, _ in hz.polygon]
    assert all(r.start.x < min(xs) < max(xs) < r.goal[0] for r in sc.robots)
    assert sc.objects == [] and sc.pedestrians == []


def test_s1_robots_start_four_to_five_metres_from_the_door() -> None:
    sc = load_scenario("S1")
    door = sc.goal_door
    assert door is not None
    cx = (door.segment[0][0] + door.segment[1][0]) / 2
    cy = (door.segment[0][1] + door.segment[1][1]) / 2
    for r in sc.robots:
        assert 4.0 <= ((r.start.x - cx) ** 2 + (r.start.y - cy) ** 2) ** 0.5 <= 5.0


def _s1() -> dict:
    return yaml.safe_load((SCENARIO_DIR / "S1.yaml").read_text())


def test_bad_value_error_names_the_field() -> None:
    data = _s1()
    data["robots"][1]["v_max"] = -1.0
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data, "test")
    assert exc.value.field == "robots.1.v_max"
    assert "robots.1.v_max" in str(exc.value)


def test_misspelled_key_is_rejected_by_name() -> None:
    data = _s1()
    data["pedestrians"] = [{"name": "p", "waypoints": [[1, 1]], "sped": 1.0}]
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert exc.value.field == "pedestrians.0.sped"


def test_lead_behaviour_must_name_a_known_robot() -> None:
    data = yaml.safe_load((SCENARIO_DIR / "S4.yaml").read_text())
    data["pedestrians"][0]["lead"]["robot"] = "ghost"
    with pytest.raises(ScenarioError, match="ghost"):
        parse_scenario(data)


def test_unknown_scenario_name_is_an_error() -> None:
    with pytest.raises(ScenarioError) as exc:
        load_scenario("S9")
    assert exc.value.field == "<file>"
