"""`reachgate replay`: a rosbag2 written here with rosbags, replayed through the gates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shared.cli import main
from tests.ros2.bags import TOPIC_MAP, write_lab_bag

pytest.importorskip("rosbags", reason="rosbags is not installed: pip install -e '.[ros2]'")

# The site rule for people (README, "World model"): the replay is what is tested here,
# and under the default sound rule one camera leaves no robot a way.
CONFIG = """
geometry:
  map:
    workspace: {exterior: [[-2.0, -3.0], [10.0, -3.0], [10.0, 3.0], [-2.0, 3.0]]}
    goal: [8.0, 0.0]
  conversion:
    world_model: {known_free_clears_people: true}
"""


def _files(tmp: Path) -> tuple[Path, Path]:
    (tmp / "map.yaml").write_text(TOPIC_MAP)
    (tmp / "reachgate.yaml").write_text(CONFIG)
    return tmp / "map.yaml", tmp / "reachgate.yaml"


def _replay(tmp: Path, bag: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, Path, str]:
    topics, cfg = _files(tmp)
    out = tmp / f"out-{bag.name}"
    rc = main(["replay", str(bag), "--map", str(topics), "--config", str(cfg), "--out", str(out)])
    captured = capsys.readouterr()
    return rc, out, captured.out + captured.err


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_recorded_go2_and_svea_get_verified_commands_out(tmp_path: Path, storage: str,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / f"lab_{storage}", seconds=3.0, storage=storage)
    rc, out, text = _replay(tmp_path, bag, capsys)
    assert rc == 0, text
    report = json.loads((out / "report.json").read_text())
    m = report["scenarios"][bag.name]
    assert m["cycles"] == 89  # 3 s at 30 Hz
    assert m["ground_truth"] is False and m["collisions"] is None and m["soundness_violations"] is None
    assert "no ground truth" in text and "no ground truth" in report["notes"]["ground_truth"]
    commands = _rows(out / "commands.jsonl")
    for rid in ("go2", "svea"):
        moving = [c for c in commands if c["robot_id"] == rid and c["v"] > 0.0]
        assert moving, f"no cmd_vel with v > 0 for {rid}"
        assert all(c["v"] <= 1.0 for c in moving)
    cycles = _rows(out / "cycles.jsonl")
    assert {c["robot_id"] for c in cycles} == {"go2", "svea"}
    # The estimate the gates saw is the recorded odometry moved into the world frame.
    last = [c for c in cycles if c["robot_id"] == "svea" and c["estimated_pose"]][-1]
    assert last["estimated_pose"][1] == pytest.approx(-1.2, abs=1e-6)
    assert 0.7 < last["estimated_pose"][0] < 0.91  # 0.3 m/s for up to 3 s
    assert all(c["truth"] is None for c in cycles)


def test_a_robot_whose_recorded_odometry_stops_is_held(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / "silent", seconds=4.0, silent_after={"svea": 1.5})
    rc, out, text = _replay(tmp_path, bag, capsys)
    assert rc == 0, text
    commands = [c for c in _rows(out / "commands.jsonl") if c["robot_id"] == "svea"]
    assert any(c["v"] > 0.0 for c in commands if c["t"] < 1.5)
    after = [c for c in commands if c["t"] > 1.5]
    first_zero = next(k for k, c in enumerate(after) if (c["v"], c["omega"]) == (0.0, 0.0))
    # Held once the last odometry is older than the sync gate's max_age (0.25 s) …
    assert after[first_zero]["t"] - 1.5 < 0.25 + 0.1, after
    # … and never moved again on the recorded robot's stale state.
    assert all((c["v"], c["omega"]) == (0.0, 0.0) for c in after[first_zero:]), after
    events = _rows(out / "events.jsonl")
    assert any(e["reason"] in ("missing_stream", "stale_input") for e in events)


def test_a_miswired_odometry_frame_is_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / "miswired", seconds=1.0, odom_frame={"svea": "map"})
    rc, _, text = _replay(tmp_path, bag, capsys)
    assert rc == 2
    assert "/svea/odom: no usable odom message for robot svea (refused: {'odom.frame_mismatch': 50})" in text


def test_a_topic_missing_from_the_bag_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / "lab", seconds=1.0)
    topics, cfg = _files(tmp_path)
    topics.write_text(TOPIC_MAP.replace("/svea/imu", "/svea/imu/data"))
    rc = main(["replay", str(bag), "--map", str(topics), "--config", str(cfg), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "/svea/imu/data: not in" in err and "(imu of robot svea)" in err


def test_replay_is_reproducible_to_the_decision(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / "lab", seconds=2.0)
    labels = []
    for k in range(2):
        topics, cfg = _files(tmp_path)
        out = tmp_path / f"o{k}"
        assert main(["replay", str(bag), "--map", str(topics), "--config", str(cfg), "--out", str(out)]) == 0
        labels.append([(c["robot_id"], c["cycle"], (c["decision"] or {}).get("label"),
                        (c["decision"] or {}).get("u_safe")) for c in _rows(out / "cycles.jsonl")])
    capsys.readouterr()
    assert labels[0] == labels[1]


def test_a_pedestrian_recorded_by_the_go2_camera_holds_it_on_replay(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A bag of the simulated lab's S3 (rendered JPEGs, noisy odometry; both robots
    standing) replayed with the lab's settings: the Go2 is approved while its view is
    clear and held once the recorded pedestrian is in the scene."""
    import yaml

    from shared.sim import load_scenario
    from shared.sim.runner import sim_settings
    from tests.ros2.bags import SIM_TOPIC_MAP, write_sim_bag

    bag = write_sim_bag(tmp_path / "s3", "S3", seconds=7.0)
    (tmp_path / "map.yaml").write_text(SIM_TOPIC_MAP)
    settings = sim_settings(load_scenario("S3"))
    (tmp_path / "lab.yaml").write_text(yaml.safe_dump(settings.model_dump(mode="json", exclude={"mqtt_password"})))
    out = tmp_path / "out"
    rc = main(["replay", str(bag), "--map", str(tmp_path / "map.yaml"), "--config", str(tmp_path / "lab.yaml"),
               "--out", str(out)])
    text = capsys.readouterr()
    assert rc == 0, text
    scenes = _rows(out / "scenes.jsonl")
    first_person = next(s["cycle_id"] for s in scenes
                        if any(o.get("label") == "person" and o.get("source") == "perception" for o in s["obstacles"]))
    go2 = [c for c in _rows(out / "cycles.jsonl") if c["robot_id"] == "go2"]

    def approved(c: dict) -> bool:
        d = c["decision"] or {}
        return d.get("sigma") == "SAFE" and d.get("label") in ("PROCEED", "AVOID_AND_PROCEED", "TURN_LEFT",
                                                                   "TURN_RIGHT")

    assert any(approved(c) for c in go2 if c["cycle"] < first_person)
    late = [c for c in go2 if c["t"] > 5.5]
    assert late and not any(approved(c) for c in late)
    report = json.loads((out / "report.json").read_text())["scenarios"]["s3"]
    assert report["perception"]["person"]["detections"] > 0
    assert {"proposal_replan", "obstacle_intersection"} & set(report["withheld_reasons"])
