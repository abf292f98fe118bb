"""Process entry points: one service or agent per OS process, and `reachgate up`.

`up` is the lab without Docker: it starts Mosquitto from `mosquitto/dev.conf` on a free
loopback port (unless a broker is given), then every service and both agents as child
processes with their logs in one folder, and stops them all - children first, broker
last - on Ctrl-C, SIGTERM, or when `--duration` elapses.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from services.agent.service import RobotAgent, agent_will
from services.agent.transport import PahoBus
from services.settings import Settings, load_settings
from shared.bus.mqtt import BrokerTls, MqttBus
from shared.clock import SystemClock
from shared.logs import configure_logging
from shared.runtime import offline_will, serve_forever
from shared.signing import generate_keypair
from shared.sim.runner import sim_settings
from shared.sim.scenario import load_scenario
from shared.sim.standalone import StandaloneSimRobot
from shared.stack import SERVICES, build_service
from shared.status import BackgroundMonitor, render
from shared.supervisor import Supervisor, die_with_parent

ROOT = Path(__file__).resolve().parent.parent


def _password(settings: Settings) -> str | None:
    return settings.mqtt_password.get_secret_value() if settings.mqtt_password else None


def default_instance() -> str:
    """Unique per process: two workers of one service never share a client id (the broker
    would disconnect one for the other, over and over) nor a health topic."""
    host = socket.gethostname().split(".")[0] or "host"
    return f"{host}-{os.getpid()}".replace("/", "_").replace("+", "_").replace("#", "_")


def _tls(settings: Settings) -> BrokerTls | None:
    return BrokerTls.configured(settings.mqtt_ca_file, settings.mqtt_cert_file, settings.mqtt_key_file)


def serve_service(name: str, settings: Settings, *, instance: str | None = None) -> int:
    instance = instance if instance is not None else default_instance()
    configure_logging(settings.log_level)
    service = build_service(name, settings)
    bus = MqttBus(url=settings.broker_url, client_id=f"reachgate-{name}-{instance}",
                  will=offline_will(name, instance), username=settings.mqtt_username,
                  password=_password(settings), tls=_tls(settings), max_payload=settings.max_payload)
    asyncio.run(serve_forever([(service, bus)], SystemClock(), instance=instance))
    return 0


def serve_agent(robot_id: str, settings: Settings, *, scenario: str) -> int:

    configure_logging(settings.log_level)
    clock = SystemClock()
    robot = StandaloneSimRobot(scenario, robot_id, clock)
    agent = RobotAgent(robot_id, robot, settings.robots[robot_id])
    bus = PahoBus(url=settings.broker_url, client_id=f"reachgate-agent-{robot_id}", will=agent_will(robot_id),
                  username=settings.mqtt_username or None, password=_password(settings),
                  tls=_tls(settings), max_payload=settings.max_payload)

    async def main() -> None:
        stepper = asyncio.create_task(robot.run())
        try:
            await serve_forever([(agent, bus)], clock, instance=robot_id)  # health per robot
        finally:
            stepper.cancel()

    asyncio.run(main())
    return 0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(port: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout}s")


def mosquitto_binary() -> str:
    found = shutil.which("mosquitto") or next(
        (p for p in ("/usr/sbin/mosquitto", "/usr/local/sbin/mosquitto") if os.access(p, os.X_OK)), None)
    if found is None:
        raise FileNotFoundError("mosquitto is not installed: `apt-get install -y mosquitto` "
                                "(or pass --broker mqtt://HOST:PORT)")
    return found


def start_mosquitto(port: int, workdir: Path) -> subprocess.Popen[bytes]:
    """Mosquitto on 127.0.0.1:`port` with the dev config; logs to `workdir/mosquitto.log`."""
    conf = (ROOT / "mosquitto" / "dev.conf").read_text()
    if "listener 1883 127.0.0.1" not in conf:
        raise ValueError("mosquitto/dev.conf: expected the line 'listener 1883 127.0.0.1'")
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / "mosquitto.conf"
    path.write_text(conf.replace("listener 1883 127.0.0.1", f"listener {port} 127.0.0.1"))
    with open(workdir / "mosquitto.log", "ab") as log:  # the child keeps its own descriptor
        proc = subprocess.Popen([mosquitto_binary(), "-c", str(path)], stdout=log, stderr=subprocess.STDOUT,
                                preexec_fn=die_with_parent)
    try:
        wait_for_port(port)
    except TimeoutError:
        proc.kill()
        raise
    return proc


def write_lab_config(scenario: str, path: Path) -> Path:
    """Settings for the simulated lab of `scenario`, as YAML (real-time: no added model latency)."""
    import yaml


    settings = sim_settings(load_scenario(scenario), vlm_latency=0.0, llm_latency=0.0)
    data = settings.model_dump(mode="json", exclude={"mqtt_password", "broker_url"})
    # Commands are signed end to end here too, with a key pair made for this run.
    private, public = generate_keypair(path.parent / "keys")
    data["command"]["signing_key_file"] = str(private)
    for robot in data["robots"].values():
        robot["command_public_keys"] = [str(public)]
    path.write_text(f"# Generated by `reachgate up` for scenario {scenario}.\n" + yaml.safe_dump(data, sort_keys=False))
    return path


def up(*, broker: str | None, config: str | None, log_dir: str, scenario: str, duration: float | None,
       view: bool = False, scene_workers: int = 1) -> int:
    """Start the stack; with `view`, show the live status view (shared/status.py) until it stops."""
    logs = Path(log_dir).resolve()
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if config:
        env["REACHGATE_CONFIG"] = str(Path(config).resolve())
    else:
        # The agents drive robots of `scenario`: give the server that lab's map, camera
        # calibration and robots, as a lab engineer would in their own YAML file.
        env["REACHGATE_CONFIG"] = str(write_lab_config(scenario, logs / "reachgate.yaml"))
        config = env["REACHGATE_CONFIG"]
    broker_proc = None
    if broker is None:
        port = free_port()
        broker_proc = start_mosquitto(port, logs)
        broker = f"mqtt://127.0.0.1:{port}"
    env["REACHGATE_BROKER_URL"] = broker
    env.setdefault("REACHGATE_LOG_LEVEL", "info")

    lab = load_settings(config)
    robots = list(lab.robots)
    commands: dict[str, list[str]] = {}
    for name in SERVICES:
        if name == "scene" and scene_workers > 1:
            # Workers share the frames through one $share group; each has its own id.
            commands.update({f"scene-{i}": ["serve", "scene", "--instance", f"up{i}"] for i in range(scene_workers)})
        else:
            commands[name] = ["serve", name]
    commands.update({f"agent-{r}": ["agent", "--robot", r, "--sim", "--scenario", scenario] for r in robots})
    print(f"reachgate up: broker {broker}" + (f" (started here, pid {broker_proc.pid})" if broker_proc else ""))
    sup = Supervisor()
    if broker_proc is not None:
        sup.adopt("mosquitto", broker_proc, lambda: start_mosquitto(port, logs), log=str(logs / "mosquitto.log"),
                  stop_rank=2)

    def spawner(name: str, args: list[str]) -> Callable[[], subprocess.Popen[bytes]]:
        def spawn() -> subprocess.Popen[bytes]:
            with open(logs / f"{name}.log", "ab") as log:  # the child keeps its own descriptor
                return subprocess.Popen([sys.executable, "-m", "shared.cli", *args], env=env, cwd=ROOT,
                                        stdout=log, stderr=subprocess.STDOUT, preexec_fn=die_with_parent)
        return spawn

    for name, args in commands.items():
        (logs / f"{name}.log").unlink(missing_ok=True)
        child = sup.add(name, spawner(name, args), log=str(logs / f"{name}.log"),
                        stop_rank=0 if name.startswith("agent-") else 1)
        assert child.proc is not None
        print(f"  {name:<14} pid {child.proc.pid:<7} log {logs / f'{name}.log'}")
    print("Ctrl-C stops everything." if duration is None else f"Stopping after {duration:.0f} s.", flush=True)
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    started = time.monotonic()
    rc = 0
    live = _LiveView(broker, sup, lab, robots=tuple(robots)).start() if view else None
    try:
        # A crashed service, agent or broker is restarted with backoff (shared/supervisor.py);
        # meanwhile the robots hold on their own (commands expire, agents stop them).
        while not stop["flag"] and (duration is None or time.monotonic() - started < duration):
            sup.tick()
            if live is not None:
                live.refresh()
            time.sleep(0.2)
    finally:
        if live is not None:
            live.stop()
        print("reachgate up: stopping …", flush=True)
        sup.stop()  # agents first: each commands its stop before it exits
        for s, h in old.items():
            signal.signal(s, h)
    print(f"reachgate up: stopped; logs in {logs}")
    return rc


class _LiveView:
    """`reachgate up`'s terminal view: the status of the stack it started (rich). The
    supervisor's own lines (exits, restarts) print above it."""

    def __init__(self, broker: str, sup: Supervisor, settings: Settings, *, robots: tuple[str, ...]) -> None:
        from rich.live import Live


        self._render = render
        self._sup = sup
        # The dev broker `up` starts is anonymous on loopback; a given broker takes the
        # credentials of the settings, as the services do.
        self.monitor = BackgroundMonitor(broker_url=broker, username=settings.mqtt_username,
                                         password=_password(settings), tls=_tls(settings), robots=robots,
                                         services=SERVICES)
        self._live = Live(self._view(), refresh_per_second=4, transient=False)

    def _view(self) -> Any:
        procs = []
        for c in self._sup.children:
            state = "running" if c.proc is not None and c.proc.poll() is None else "restarting"
            if c.restarts:
                state += f" (restarted {c.restarts}×)"
            procs.append((c.name, c.proc.pid if c.proc is not None else 0, state))
        return self._render(self.monitor.snapshot(), procs)

    def start(self) -> _LiveView:
        self.monitor.start()
        self._live.start()
        return self

    def refresh(self) -> None:
        self._live.update(self._view())

    def stop(self) -> None:
        self._live.stop()
        self.monitor.stop()
