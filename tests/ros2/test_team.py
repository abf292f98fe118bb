"""The team file: the robots the gates verify, loaded from one validated YAML."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from services.agent.ros2.agent import broker_login
from services.settings import Settings, default_robots, load_settings
from shared.team import TeamFileError, load_team
from tests.pipeline.harness import Stack, lab_settings

ROOT = Path(__file__).resolve().parents[2]

CART = """
  cart:
    footprint_radius: 0.3
    v_max: 0.5
    v_cruise: 0.3
    goal: [8.0, -2.3]
    adapter: {kind: external}
"""


def _team(tmp: Path, text: str) -> Path:
    p = tmp / "team.yaml"
    p.write_text(text)
    return p


def test_the_committed_team_file_loads_the_lab_the_gates_default_to() -> None:
    s = Settings(team_file=ROOT / "config" / "team.yaml")
    assert list(s.robots) == ["go2", "svea"]
    fields = ("platform", "camera", "footprint_radius", "v_max", "omega_max", "v_cruise", "dv", "domega",
              "disturbance", "max_curvature")
    for rid, default in default_robots().items():
        assert {f: getattr(s.robots[rid], f) for f in fields} == {f: getattr(default, f) for f in fields}
    # The camera robot's calibration comes along into the geometry gate.
    assert (s.geometry.camera.width, s.geometry.camera.height) == (1280, 720)
    assert s.robots["svea"].adapter.kind == "ros2"


def test_a_settings_file_names_the_team_file(tmp_path: Path) -> None:
    cfg = tmp_path / "reachgate.yaml"
    cfg.write_text(f"team_file: {ROOT / 'config' / 'team.yaml'}\nsync: {{max_age: 0.3}}\n")
    s = load_settings(cfg)
    assert set(s.robots) == {"go2", "svea"} and s.sync.max_age == 0.3


def test_robots_given_twice_is_an_error_not_a_silent_merge() -> None:
    with pytest.raises(ValidationError, match="robots: given both inline and through team_file"):
        Settings(team_file=ROOT / "config" / "team.yaml", robots=default_robots())


async def test_a_third_robot_is_a_few_lines_and_the_gates_command_it(tmp_path: Path) -> None:
    base = yaml.safe_load((ROOT / "config" / "team.yaml").read_text())
    text = "robots:\n" + "\n".join("  " + line for line in yaml.safe_dump(
        {rid: {k: v for k, v in r.items() if k not in ("adapter", "credentials", "camera_calibration")}
         for rid, r in base["robots"].items()}, sort_keys=False).splitlines()) + CART
    team = _team(tmp_path, text)
    lab = lab_settings()
    settings = Settings(team_file=team, geometry=lab.geometry)
    assert list(settings.robots) == ["go2", "svea", "cart"]
    stack = Stack(settings, bus_kind="memory", starts={"cart": (0.0, -2.3, 0.0)})
    # The harness plays every robot with its kinematic fake; goals come from the team file.
    await stack.start()
    try:
        await stack.wait_for(lambda: all(stack.safe_commands(r) for r in ("go2", "svea", "cart")), 60.0,
                             "SAFE commands for all three robots")
        assert max(c.u_safe.v for c in stack.safe_commands("cart")) <= 0.5 + 1e-9  # its own v_max
    finally:
        await stack.stop()


@pytest.mark.parametrize(("edit", "expected"), [
    ("    v_max: -1.0\n", "robots.svea.v_max: Input should be greater than 0"),
    ("    footprint_radious: 0.3\n", "robots.svea.footprint_radious: Extra inputs are not permitted"),
    ("    camera_calibration: cameras/go2_front.yaml\n",
     "robots.svea: Value error, camera_calibration: only the camera robot"),
    ("    credentials: {username: svea, password_env: A, password_file: b}\n",
     "robots.svea.credentials: Value error, expected exactly one of password_env or password_file"),
    ("    adapter: {kind: ros2, imu: {topic: /svea/imu, frame_id: imu, rate_hz: 100},"
     " cmd_vel: {topic: /svea/cmd_vel}}\n", "robots.svea.adapter.ros2.odom: Field required"),
    ("    adapter: {kind: can_bus}\n", "robots.svea.adapter: Input tag 'can_bus' found using 'kind'"),
    ("    camera: true\n", "robots: exactly one camera robot is supported, got ['go2', 'svea']"),
])
def test_errors_name_the_file_the_robot_and_the_field(tmp_path: Path, edit: str, expected: str) -> None:
    text = "robots:\n  go2: {platform: go2, camera: true}\n  svea:\n    platform: svea\n" + edit
    team = _team(tmp_path, text)
    with pytest.raises(TeamFileError) as exc:
        load_team(team)
    assert any(line.startswith(f"{team}: {expected}") for line in str(exc.value).splitlines()), str(exc.value)


def test_an_unreadable_or_empty_team_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(TeamFileError, match="cannot read"):
        load_team(tmp_path / "missing.yaml")
    with pytest.raises(TeamFileError, match="robots: Field required"):
        load_team(_team(tmp_path, ""))


def test_robot_credentials_come_from_the_environment_never_the_file(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    team = _team(tmp_path, "robots:\n  svea:\n    credentials: {username: svea, password_env: SVEA_PW}\n")
    s = Settings(team_file=team)
    with pytest.raises(ValueError, match="environment variable SVEA_PW is not set"):
        broker_login("svea", s)
    monkeypatch.setenv("SVEA_PW", "s3cret")
    assert broker_login("svea", s) == ("svea", "s3cret")
    (tmp_path / "pw").write_text("from-file\n")
    team = _team(tmp_path, "robots:\n  svea:\n    credentials: {username: svea, password_file: pw}\n")
    assert broker_login("svea", Settings(team_file=team)) == ("svea", "from-file")


async def test_a_camera_less_team_moves_on_the_map_alone(tmp_path: Path) -> None:
    """No camera robot: geometry publishes map-only scenes (its tick offers `None` to a
    LatestOnly mailbox, which used to assert and kill the loop: every cycle `no_scene`)."""
    team = _team(tmp_path, "robots:\n" + CART.replace("adapter: {kind: external}", "adapter: {kind: sim}"))
    settings = Settings(team_file=team, geometry=lab_settings().geometry)
    assert settings.camera_robot is None
    stack = Stack(settings, bus_kind="memory", starts={"cart": (0.0, -2.3, 0.0)})
    await stack.start()
    try:
        await stack.wait_for(lambda: bool(stack.safe_commands("cart")), 20.0, "a SAFE command for the cart")
    finally:
        await stack.stop()


def test_the_environment_can_name_the_team_file(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("REACHGATE_TEAM_FILE", str(ROOT / "config" / "team.yaml"))
    assert Settings().robots["svea"].adapter.kind == "ros2"


def test_reachgate_agent_refuses_a_simulated_robot_without_sim(capsys: pytest.CaptureFixture[str]) -> None:
    from shared.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["agent", "--robot", "go2"])
    assert exc.value.code == 2
    assert "robots.go2.adapter is 'sim'" in capsys.readouterr().err
