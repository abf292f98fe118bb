"""deploy/compose.yaml and deploy/Dockerfile: schema-valid, and wired the way DESIGN.md says."""

from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "deploy" / "compose.yaml"
DOCKERFILE = ROOT / "deploy" / "Dockerfile"
GATES = ("sync", "scene", "geometry", "reasoner", "reach", "command")
ROBOTS = ("go2", "svea")


def _compose() -> dict[str, Any]:
    data = yaml.safe_load(COMPOSE.read_text())  # safe_load resolves the `<<` merge keys
    assert isinstance(data, dict)
    return data


def _services() -> dict[str, dict[str, Any]]:
    return _compose()["services"]


def _argv(service: dict[str, Any]) -> list[str]:
    cmd = service.get("command", [])
    return shlex.split(cmd) if isinstance(cmd, str) else list(cmd)


def test_compose_file_matches_the_compose_spec_schema() -> None:
    check = Path(sys.executable).with_name("check-jsonschema")
    cmd = [str(check)] if check.exists() else [sys.executable, "-m", "check_jsonschema"]
    result = subprocess.run(
        [*cmd, "--builtin-schema", "vendor.compose-spec", str(COMPOSE)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_every_gate_has_a_service_on_the_image_with_the_broker() -> None:
    services = _services()
    for gate in GATES:
        svc = services[gate]
        assert _argv(svc) == ["reachgate", "serve", gate]
        assert svc["build"]["dockerfile"] == "deploy/Dockerfile"
        assert svc["restart"] == "unless-stopped"
        assert "mosquitto" in svc["depends_on"]
        env = svc["environment"]
        assert env["REACHGATE_BROKER_URL"] == "mqtt://mosquitto:1883"
        assert env["REACHGATE_MQTT_USERNAME"] == f"reachgate-{gate}"  # one account per service
        assert f"REACHGATE_{gate.upper()}_PASSWORD" in env["REACHGATE_MQTT_PASSWORD"]
        assert env["REACHGATE_CONFIG"].startswith("/etc/reachgate/")
        assert "profiles" not in svc


def test_model_services_use_ollama_and_wait_for_it() -> None:
    services = _services()
    for gate, key in (("scene", "SCENE"), ("reasoner", "REASONER")):
        svc = services[gate]
        assert "ollama" in svc["depends_on"]
        assert svc["environment"][f"REACHGATE_{key}__OLLAMA_HOST"] == "http://ollama:11434"
        assert f"REACHGATE_{key}__BACKEND" in svc["environment"]


def test_ollama_reserves_the_gpu_and_keeps_models_in_a_volume() -> None:
    ollama = _services()["ollama"]
    (device,) = ollama["deploy"]["resources"]["reservations"]["devices"]
    assert device["driver"] == "nvidia" and "gpu" in device["capabilities"]
    assert any(str(v).endswith(":/root/.ollama") for v in ollama["volumes"])
    assert "ports" not in ollama  # only the model services talk to it
    assert "ollama pull qwen2.5vl:7b" in COMPOSE.read_text()
    assert "ollama pull qwen3:8b" in COMPOSE.read_text()


def test_broker_runs_the_production_config_with_passwd_and_acl() -> None:
    mqtt = _services()["mosquitto"]
    assert mqtt["image"].startswith("eclipse-mosquitto:2")
    mounts = {v.split(":")[1]: v.split(":")[0] for v in mqtt["volumes"] if v.startswith("../")}
    assert mounts["/mosquitto/config/mosquitto.conf"] == "../mosquitto/production.conf"
    assert mounts["/mosquitto/config/passwd"] == "../mosquitto/passwd"
    assert mounts["/mosquitto/config/acl"] == "../mosquitto/acl"
    for host_path in ("../mosquitto/production.conf", "../mosquitto/acl"):
        assert (COMPOSE.parent / host_path).is_file()
    assert mounts["/mosquitto/config/certs"] == "../mosquitto/certs"
    # Only the TLS listener is published outside the host.
    assert mqtt["ports"] == ["8883:8883"]
    acl_users = {ln.split()[1] for ln in (COMPOSE.parent / "../mosquitto/acl").read_text().splitlines()
                 if ln.startswith("user ")}
    assert {f"reachgate-{g}" for g in GATES} <= acl_users


def test_simulated_agents_are_behind_the_sim_robots_profile_with_own_accounts() -> None:
    services = _services()
    for robot in ROBOTS:
        svc = services[f"agent-{robot}"]
        assert svc["profiles"] == ["sim-robots"]
        assert _argv(svc) == ["reachgate", "agent", "--robot", robot, "--sim"]
        assert svc["environment"]["REACHGATE_MQTT_USERNAME"] == robot


def test_no_password_is_written_in_the_compose_file() -> None:
    for name, svc in _services().items():
        pw = (svc.get("environment") or {}).get("REACHGATE_MQTT_PASSWORD")
        if pw is not None:
            assert pw.startswith("${") and ":?" in pw, (
                f"{name}: password must come from deploy/.env"
            )


def test_every_reachgate_command_names_a_known_subcommand() -> None:
    from shared import cli

    commands = [(n, _argv(s)) for n, s in _services().items() if _argv(s)[:1] == ["reachgate"]]
    assert commands, "compose.yaml runs no reachgate command"
    for name, argv in commands:
        assert len(argv) >= 2 and argv[1] in cli.SUBCOMMANDS, f"{name}: unknown subcommand {argv}"
        if argv[1] == "serve":
            assert argv[2:3] and argv[2] in cli.SERVICES, f"{name}: unknown service {argv}"
    served = {argv[2] for _, argv in commands if argv[1] == "serve"}
    assert served == set(cli.SERVICES), "every service of shared.cli.SERVICES runs in compose"


def test_dockerfile_is_one_slim_non_root_image_with_help_as_default() -> None:
    text = DOCKERFILE.read_text()
    lines = [
        ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")
    ]
    froms = [ln for ln in lines if ln.startswith("FROM ")]
    assert froms == ["FROM python:3.11-slim"]
    assert any(ln.startswith("RUN pip install .") for ln in lines)
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert lines[-1] == 'CMD ["reachgate", "--help"]'
    # Every path the Dockerfile copies exists, so `docker build` cannot fail on COPY.
    for ln in lines:
        if ln.startswith("COPY ") and "--from" not in ln:
            for src in ln.split()[1:-1]:
                assert (ROOT / src).exists() or src == "README.md", f"COPY source missing: {src}"
