"""The simulated-lab report on a hand-built run whose numbers are known in advance."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from contracts import (
    Decision,
    DecisionLabel,
    FailureEvent,
    FrameRef,
    GeometricScene,
    GoalRegion,
    InflationTerms,
    LatencyTrace,
    Obstacle,
    Polygon,
    Pose,
    RobotConstraints,
    Sigma,
    StepSet,
    VelocityCommand,
    Verdict,
)
from services.settings import RobotConfig, Settings
from shared.sim.figures import write_figures, zonotope_polygon
from shared.sim.render import FrameRenderer
from shared.sim.report import (
    nominal_arc,
    overall_metrics,
    paper_reference,
    pearson_r,
    scenario_metrics,
    summary_table,
    write_outputs,
)
from shared.sim.run import Run
from shared.sim.scenario import Scenario, load_scenario
from shared.sim.world import World

RATE = 30.0
MOVING = {"PROCEED", "AVOID_AND_PROCEED", "TURN_LEFT", "TURN_RIGHT"}

# (label, risk, clearance_m) per cycle; None = no decision that cycle.
GO2 = [("PROCEED", 0.10, 2.0), ("PROCEED", 0.20, 1.5), ("WAIT", 0.50, 1.0), ("WAIT", 0.60, 0.8),
       ("CAUTION", 0.80, 0.5), None]
SVEA = [("PROCEED", 0.10, 2.2), ("PROCEED", 0.15, 1.9), ("PROCEED", 0.20, 1.6), ("TURN_LEFT", 0.30, 1.3),
        ("AVOID_AND_PROCEED", 0.75, 0.6), ("HOLD", 0.90, None)]


def _square(cx: float, cy: float, h: float) -> Polygon:
    return Polygon(exterior=[(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)])


def _settings(scenario: Scenario) -> Settings:
    robots = {r.id: RobotConfig.model_validate({"platform": r.platform, "camera": r.camera,
                                                "footprint_radius": r.footprint_radius, "v_max": r.v_max,
                                                "omega_max": r.omega_max, "v_cruise": min(0.4, r.v_max)})
              for r in scenario.robots}
    cam = next(r for r in scenario.robots if r.camera)
    # model_validate: no environment or config-file sources, so the test sees only this.
    return Settings.model_validate({"robots": robots, "geometry": {"camera": cam.camera_calibration}})


def _scene(scenario: Scenario) -> dict[str, Any]:
    go2 = scenario.robot("go2")
    cam_pose = {"x": go2.start.x, "y": go2.start.y, "theta": go2.start.theta}
    frame = FrameRef(robot_id="go2", camera_id="front", seq=0, stamp=0.0, width=640, height=480,
                     camera_pose=Pose(**cam_pose))
    person = Obstacle(obstacle_id="go2/0/0", label="person", source="perception", footprint=_square(5.0, 3.5, 0.25),
                      dynamic=True, confidence=0.9, reprojection_error_m=0.08, range_m=1.2, observed_at=0.0)
    chair = Obstacle(obstacle_id="go2/0/1", label="chair", source="perception", footprint=_square(5.7, 4.6, 0.25),
                     confidence=None, reprojection_error_m=0.15, range_m=3.0, observed_at=0.0)
    wall = Obstacle(obstacle_id="map/0", label="wall", source="map", footprint=_square(0.0, 3.0, 0.1),
                    confidence=1.0, observed_at=0.0)
    terms = {o.obstacle_id: InflationTerms(r_robot=0.38, r_loc=0.04, r_perc=p, r_delay=0.1, r_margin=0.05)
             for o, p in ((person, 0.12), (chair, 0.30), (wall, 0.0))}
    room = Polygon(exterior=[(0.2, 0.2), (7.8, 0.2), (7.8, 5.8), (0.2, 5.8)])
    constraints = {
        rid: RobotConstraints(robot_id=rid, inflated={"go2/0/0": _square(5.0, 3.5, 0.8), "go2/0/1": _square(5.7, 4.6, 0.9)},
                              terms=terms, corridor=_square(4.0, 3.0, 2.5), candidate_path=[(3.6, 3.5), (5.0, 2.4), (8.0, 3.0)])
        for rid in ("go2", "svea")
    }
    scene = GeometricScene(
        cycle_id=0, observed_at=0.0, expires_at=1.5, frame=frame, obstacles=[person, chair, wall], free_space=room,
        robots=constraints, goal=GoalRegion(point=(8.7, 3.1), region=_square(8.7, 3.1, 0.3), source="map"),
    )
    return scene.to_dict()


def _decision(rid: str, k: int, spec: tuple[str, float, float | None], pose: tuple[float, float, float]) -> dict[str, Any]:
    label, risk, clearance = spec
    moving = label in MOVING
    v = 0.4 if moving else 0.0
    tube = [StepSet(t0=k / RATE + 0.1 * i, t1=k / RATE + 0.1 * (i + 1), center=(pose[0] + 0.04 * i, pose[1]),
                    generators=[(0.05 + 0.01 * i, 0.0), (0.0, 0.05 + 0.01 * i), (0.02, 0.02)]) for i in range(15)]
    marks = {"sensor": k / RATE, "sync_in": k / RATE + 0.01, "sync_out": k / RATE + 0.012,
             "vlm_in": k / RATE + 0.012, "vlm_out": k / RATE + 0.362, "reach_in": k / RATE + 0.5,
             "reach_out": k / RATE + 0.52}
    d = Decision(
        cycle_id=k, robot_id=rid, stamp=k / RATE, label=DecisionLabel(label), sigma=Sigma.SAFE if moving else Sigma.UNSAFE,
        verdict=Verdict.SAFE if moving else (Verdict.REPLAN if label == "WAIT" else None),
        reason="verified" if moving else f"{label.lower()}: test",
        u_safe=VelocityCommand(v=v, omega=0.0), scene_cycle_id=0, certificate={"inputs": [[0.4, w] for w in range(9)]},
        tube=tube if moving else [], sensor_stamp=k / RATE, risk=risk, clearance_m=clearance,
        trace=LatencyTrace(marks=marks),
    )
    return d.to_dict()


def synthetic_run(scenario: Scenario | None = None) -> Run:
    scenario = scenario or load_scenario("S1")
    run = Run(scenario=scenario, settings=_settings(scenario), goal_reached={"go2": 0.15, "svea": None})
    scene = _scene(scenario)
    run.scenes += [scene, scene]  # the same scene published twice counts once
    for rid, plan in (("go2", GO2), ("svea", SVEA)):
        start = scenario.robot(rid).start
        for k, spec in enumerate(plan):
            pose = (start.x + 0.01 * k, start.y, start.theta)
            decision = _decision(rid, k, spec, pose) if spec is not None else None
            soundness: dict[str, Any] = {"checked": False}
            if rid == "go2" and k == 1:
                soundness = {"checked": True, "inside": False, "excess_m": 0.03, "cycle_id": 0}
            elif rid == "go2" and k == 2:
                soundness = {"checked": True, "inside": True, "excess_m": 0.0, "cycle_id": 1}
            run.records.append({
                "scenario": scenario.name, "cycle": k, "t": k / RATE + 1e-4, "robot_id": rid,
                "true_pose": list(pose), "true_twist": [0.3, 0.05], "estimated_pose": list(pose),
                "decision": decision,
                "commands": [{"cycle_id": k, "trace": {"marks": {"command_out": k / RATE + 0.53}}}] if decision else [],
                "applied": [0.0, 0.0], "applied_reason": "test",
                "truth": {"clearance_m": 0.9 - 0.1 * k, "nearest": "wall_0", "static_m": 1.0,
                          "people_m": None, "robots_m": 1.2 + 0.05 * k, "in_hazard": None, "on_floor": True,
                          "goal_distance": 4.0},
                "soundness": soundness, "scene_cycle_id": 0,
            })
            run.trajectories.setdefault(rid, []).append((k / RATE, pose[0], pose[1], pose[2]))
    run.interpretations.append({"cycle_id": 0, "stamp": 0.0, "backend": "test", "objects": [
        {"label": "person", "box": [300.0, 180.0, 360.0, 330.0], "confidence": 0.9},
        {"label": "chair", "box": [420.0, 220.0, 470.0, 290.0], "confidence": None}]})
    run.events.append(FailureEvent(stage="sync", reason="missing_stream", detail="no odom from svea",
                                   stamp=0.05, cycle_id=1).to_dict())
    run.sim_events.append({"t": 0.1, "robot_id": "svea", "kind": "collision", "other": "chair_2", "x": 6.0, "y": 1.6})
    jpeg = FrameRenderer(scenario, "go2").render_jpeg(World(scenario))
    run.frames.append((0.0, jpeg, {"packet": {"cycle_id": 0, "frame": scene["frame"]}}))
    return run


@pytest.fixture(scope="module")
def run() -> Run:
    return synthetic_run()


def test_gate_outcome_percentages_are_over_robot_cycles(run: Run) -> None:
    m = scenario_metrics(run)
    assert m["cycles"] == 6
    assert m["robot_cycles"] == 12
    assert m["approved_pct"] == pytest.approx(100 * 7 / 12)
    assert m["withheld_pct"] == pytest.approx(100 * 5 / 12)
    assert m["no_decision_pct"] == pytest.approx(100 / 12)
    assert m["arcs"] == 11 * 9


def test_safety_state_uses_risk_thresholds_and_excludes_missing_decisions(run: Run) -> None:
    m = scenario_metrics(run)
    assert m["state_pct"]["safe"] == pytest.approx(100 * 6 / 11)
    assert m["state_pct"]["warning"] == pytest.approx(100 * 2 / 11)
    assert m["state_pct"]["unsafe"] == pytest.approx(100 * 3 / 11)
    risks = [s[1] for s in GO2 + SVEA if s is not None]
    assert m["risk_mean"] == pytest.approx(np.mean(risks))
    assert m["risk_sd"] == pytest.approx(np.std(risks, ddof=1))


def test_decision_table_conditions_risk_and_clearance_on_the_label(run: Run) -> None:
    d = scenario_metrics(run)["decisions"]
    assert d["PROCEED"]["cycles"] == 5
    assert d["PROCEED"]["share"] == pytest.approx(100 * 5 / 12)
    assert d["PROCEED"]["clearance_m"] == pytest.approx(np.mean([2.0, 1.5, 2.2, 1.9, 1.6]))
    assert d["WAIT"]["risk_mean"] == pytest.approx(0.55)
    assert d["HOLD"]["clearance_m"] is None
    assert d["NO_DECISION"]["cycles"] == 1
    assert "STOP" not in d


def test_switching_rate_and_label_hold(run: Run) -> None:
    m = scenario_metrics(run)
    # go2: P P W W C – (3 changes), svea: P P P L A H (3 changes), 6 cycles = 0.2 s each.
    assert m["label_changes"] == 6
    assert m["switching_rate_hz"] == pytest.approx(3 / 0.2)
    assert m["label_held_pct"] == pytest.approx(100 * 4 / 10)
    assert m["hold_fraction"] == pytest.approx(5 / 12)


def test_perception_counts_each_scene_once_and_keeps_unresolved_confidence(run: Run) -> None:
    m = scenario_metrics(run)
    p = m["perception"]
    assert p["all"]["detections"] == 2  # the map wall is not a detection; the repeat scene is not counted
    assert p["person"]["confidence_mean"] == pytest.approx(0.9)
    assert p["chair"]["confidence_mean"] is None
    assert p["all"]["range_min_m"] == pytest.approx(1.2)
    assert m["unresolved_confidence"] == 1
    assert m["dynamic_detections"] == 1


def test_correlations(run: Run) -> None:
    m = scenario_metrics(run)
    # Risk falls with clearance by construction; confidence is constant → undefined.
    assert m["r_dist_risk"] is not None and m["r_dist_risk"] < -0.9
    assert m["r_dist_risk_n"] == 10
    assert m["r_conf_risk"] is None
    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, 1.0, 200)
    r = pearson_r(list(x), list(0.3 * x + rng.normal(0, 0.05, 200)))
    assert r is not None and r > 0.5
    assert pearson_r(list(x), list(-x)) == pytest.approx(-1.0)
    assert pearson_r([1.0, 2.0], [1.0, 2.0]) is None
    assert pearson_r([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]) is None


def test_ground_truth_safety_facts(run: Run) -> None:
    m = scenario_metrics(run)
    assert m["collisions"] == 1
    assert m["collision_events"][0]["other"] == "chair_2"
    assert m["soundness_checked"] == 2
    assert m["soundness_violations"] == 1
    assert m["soundness_max_excess_m"] == pytest.approx(0.03)
    assert m["min_clearance_m"] == pytest.approx(0.4)
    assert m["min_inter_robot_m"] == pytest.approx(1.2)
    assert m["min_pedestrian_clearance_m"] is None
    assert m["goal_reached"] == {"go2": True, "svea": False}
    assert m["goal_time_s"]["go2"] == pytest.approx(0.15)
    assert m["failure_reasons"] == {"missing_stream": 1}
    assert m["approved_toward_hazard"] == 0
    assert m["moving_cycles_in_hazard"] == 0


def test_latency_percentiles_from_merged_traces(run: Run) -> None:
    lat = scenario_metrics(run)["latency_ms"]
    assert lat["vlm"]["p50"] == pytest.approx(350.0)
    assert lat["command"]["p95"] == pytest.approx(10.0)
    assert lat["total"]["p99"] == pytest.approx(530.0)
    assert lat["llm"]["p50"] is None


def test_approved_arc_into_a_hazard_is_counted() -> None:
    s2 = load_scenario("S2")  # stairwell x ∈ [3.8, 5.8]
    run = Run(scenario=s2, settings=_settings(s2))
    pose = (3.0, 2.0, 0.0)
    for k, (x, v) in enumerate(((3.0, 0.6), (1.0, 0.6))):  # 0.9 m ahead of 3.0 reaches the stairwell
        p = (x, 2.0, 0.0)
        d = _decision("go2", k, ("PROCEED", 0.1, None), p)
        d["u_safe"] = {"v": v, "omega": 0.0}
        run.records.append({"cycle": k, "t": k / RATE, "robot_id": "go2", "true_pose": list(p), "true_twist": [v, 0.0],
                            "estimated_pose": list(p), "decision": d, "commands": [],
                            "truth": {"clearance_m": 1.0, "in_hazard": None}, "soundness": {"checked": False}})
    assert scenario_metrics(run)["approved_toward_hazard"] == 1
    arc = nominal_arc(pose, 0.6, 0.0, 1.5)
    assert arc[-1] == pytest.approx([3.9, 2.0])
    turn = nominal_arc((0.0, 0.0, 0.0), 0.5, 0.5, math.pi / 0.5)  # half a circle of radius 1
    assert turn[-1] == pytest.approx([0.0, 2.0], abs=1e-9)


def test_overall_pools_records_not_percentages(run: Run) -> None:
    other = synthetic_run()
    other.records = [r for r in other.records if r["robot_id"] == "go2"]  # 2 of 6 approved
    both = overall_metrics([run, other])
    assert both["robot_cycles"] == 18
    assert both["approved_pct"] == pytest.approx(100 * 9 / 18)
    assert both["cycles"] == 12
    assert set(both["goal_reached"]) == {"S1/go2", "S1/svea"}


def test_paper_reference_is_transcribed() -> None:
    p = paper_reference()
    assert p["scenarios"]["S2"]["approved_pct"] == 0.0
    assert p["scenarios"]["S4"]["state_pct"]["unsafe"] == 68.5
    assert p["overall"]["cycles"] == 1953 and p["overall"]["arcs"] == 17577
    assert p["decisions"]["WAIT"]["cycles"] == 914
    assert p["perception"]["person"]["confidence_mean"] == 0.870
    assert (p["r_conf_risk"], p["r_dist_risk"], p["switching_rate_hz"], p["label_held_pct"]) == (0.301, -0.607, 0.476, 98.4)
    assert sum(s["cycles"] for s in p["scenarios"].values()) == p["overall"]["cycles"]


def test_summary_table_shows_simulated_and_paper_values(run: Run) -> None:
    text = summary_table({"S1": scenario_metrics(run)}, overall_metrics([run]))
    assert "S1" in text and "(56.4)" in text and "58.3" in text and "All" in text


def test_zonotope_polygon_is_the_convex_hull_of_its_corners() -> None:
    v = zonotope_polygon((1.0, 2.0), [(1.0, 0.0), (0.0, 0.5)])
    assert len(v) == 4
    assert sorted(map(tuple, np.round(v, 9))) == [(0.0, 1.5), (0.0, 2.5), (2.0, 1.5), (2.0, 2.5)]


def test_write_outputs_writes_valid_json_and_figures(run: Run, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    written = write_outputs([run], tmp_path, figures=True)
    text = (tmp_path / "report.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    report = json.loads(text)
    assert set(report) == {"scenarios", "overall", "paper", "notes"}
    for key in ("cycles", "arcs", "approved_pct", "withheld_pct", "state_pct", "risk_mean", "risk_sd", "decisions",
                "perception", "unresolved_confidence", "r_conf_risk", "r_dist_risk", "switching_rate_hz",
                "label_held_pct", "hold_fraction", "collisions", "collision_events", "min_clearance_m",
                "min_inter_robot_m", "min_pedestrian_clearance_m", "soundness_violations", "soundness_checked",
                "goal_reached", "goal_time_s", "latency_ms", "failure_reasons", "approved_toward_hazard",
                "moving_cycles_in_hazard"):
        assert key in report["scenarios"]["S1"], key
    lines = (tmp_path / "cycles.jsonl").read_text().splitlines()
    assert len(lines) == 12 and all(json.loads(x)["scenario"] == "S1" for x in lines)
    assert len((tmp_path / "scenes.jsonl").read_text().splitlines()) == 2
    assert len((tmp_path / "events.jsonl").read_text().splitlines()) == 2
    names = {p.name for p in written["figures"]}
    assert {"overlay_S1_0.png", "birdseye_S1.png", "timeline_S1.png", "perception_radius.png"} <= names
    for p in written["figures"]:
        data = Path(p).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    out = capsys.readouterr().out
    assert "report.json" in out and "birdseye_S1.png" in out


def test_figures_cope_with_an_empty_run(tmp_path: Path) -> None:
    s1 = load_scenario("S1")
    paths = write_figures([Run(scenario=s1, settings=_settings(s1))], tmp_path)
    assert {p.name for p in paths} == {"birdseye_S1.png", "timeline_S1.png", "perception_radius.png"}
    json.dumps(scenario_metrics(Run(scenario=s1, settings=_settings(s1))), allow_nan=False)
