"""The ROS 2 adapter end to end: a fake ROS 2 robot process on real Cyclone DDS (loopback),
the agents with `Ros2Robot` over real Mosquitto, and the five gates.

What a lab would see: cmd_vel arrives on DDS for a safe scene, stops within T_valid when
the broker dies, and a robot whose odometry stops is held (and reported by name).
"""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from contracts import Odometry
from contracts import topics as T
from services.agent.service import RobotAgent, agent_will
from services.settings import Settings
from shared.bus import Message
from shared.clock import SystemClock
from shared.geometry.convert import MapPrior
from shared.runtime import start_service
from tests.jsonl import json_objects
from tests.pipeline.harness import Stack

pytestmark = [pytest.mark.mqtt, pytest.mark.dds]

ROOT = Path(__file__).resolve().parents[2]

TEAM = """
robots:
  go2:
    platform: go2
    camera: true
    footprint_radius: 0.35
    v_cruise: 0.4
    goal: [8.0, 1.0]
    rates: {odom: 60, imu: 60, state: 10, camera: 20}
    localisation: {sigma_xy: 0.01, sigma_theta: 0.005}
    adapter:
      kind: ros2
      domain_id: DOMAIN
      odom: {topic: /go2/odom, frame_id: odom, child_frame_id: base_link, rate_hz: 30}
      imu: {topic: /go2/imu, frame_id: imu_link, rate_hz: 30}
      camera: {topic: /go2/camera/compressed, frame_id: camera_front, rate_hz: 10}
      cmd_vel: {topic: /go2/cmd_vel, type: Twist}
      odom_to_world: [0.0, 1.0, 0.0]
  svea:
    platform: svea
    footprint_radius: 0.32
    v_cruise: 0.4
    goal: [8.0, -1.2]
    rates: {odom: 60, imu: 60, state: 10, camera: 10}
    localisation: {sigma_xy: 0.01, sigma_theta: 0.005}
    adapter:
      kind: ros2
      domain_id: DOMAIN
      odom: {topic: /svea/odom, frame_id: odom, child_frame_id: base_link, rate_hz: 30}
      imu: {topic: /svea/imu, frame_id: imu_link, rate_hz: 30}
      cmd_vel: {topic: /svea/cmd_vel, type: TwistStamped}
      odom_to_world: [0.0, -1.2, 0.0]
"""


def _settings(tmp: Path, domain: int) -> Settings:
    team = tmp / "team.yaml"
    team.write_text(TEAM.replace("DOMAIN", str(domain)))
    from contracts import Polygon

    workspace = Polygon(exterior=[(-2.0, -3.0), (10.0, -3.0), (10.0, 3.0), (-2.0, 3.0)])
    # The site rule for people (README, "World model"): the bridge is what is tested here.
    return Settings(team_file=team, geometry={"map": MapPrior(workspace=workspace, goal=(8.0, 0.0)),
                                              "conversion": {"world_model": {"known_free_clears_people": True}}})


class FakeRobotProcess:
    def __init__(self, tmp: Path, settings: Settings, domain: int) -> None:
        self.out = tmp / "cmd_vel.jsonl"
        self.control = tmp / "control"
        self.control.mkdir()
        robots: dict[str, Any] = {}
        for rid, cfg in settings.robots.items():
            a = cfg.adapter
            robots[rid] = {"odom": a.odom.topic, "imu": a.imu.topic,  # type: ignore[union-attr]
                           "camera": a.camera.topic if a.camera else None,  # type: ignore[union-attr]
                           "cmd_vel": a.cmd_vel.topic, "cmd_type": a.cmd_vel.type,  # type: ignore[union-attr]
                           "odom_rate": 30, "imu_rate": 30, "camera_rate": 10,
                           "sigma_xy": 0.02, "sigma_theta": 0.01}
        spec = tmp / "robot.json"
        spec.write_text(json.dumps({"domain_id": domain, "out": str(self.out), "control": str(self.control),
                                    "robots": robots}))
        self.proc = subprocess.Popen([sys.executable, "-m", "tests.fakes.ros2_robot", str(spec)], cwd=ROOT,
                                     env={**os.environ, "PYTHONPATH": str(ROOT)},
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)

    def commands(self, robot: str) -> list[dict[str, Any]]:
        rows = json_objects(self.out)  # the fake robot may be mid-line: whole lines only
        return [r for r in rows if r["robot"] == robot]

    def moving(self, robot: str) -> bool:
        cmds = self.commands(robot)
        return bool(cmds) and cmds[-1]["v"] > 0.0

    def stopped(self, robot: str) -> bool:
        cmds = self.commands(robot)
        return bool(cmds) and cmds[-1]["v"] == 0.0 and cmds[-1]["omega"] == 0.0

    def silence_odometry(self, robot: str) -> None:
        (self.control / f"{robot}.odom_off").touch()

    def stop(self) -> str:
        self.proc.terminate()
        try:
            out, _ = self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return out.decode(errors="replace")


async def _bridge(tmp: Path, broker: Any, domain: int) -> tuple[Stack, FakeRobotProcess, dict[str, Any]]:
    from services.agent.ros2.agent import ros2_robot
    from services.agent.transport import PahoBus

    settings = _settings(tmp, domain)
    fake = FakeRobotProcess(tmp, settings, domain)
    stack = Stack(settings, bus_kind="mqtt", broker_url=broker.url)
    await stack.start(agents=False)
    clock = SystemClock()
    adapters: dict[str, Any] = {}
    for rid, cfg in settings.robots.items():
        robot = ros2_robot(rid, cfg, clock)
        agent = RobotAgent(rid, robot, cfg, keep_log=True)
        adapters[rid] = robot
        stack.agents[rid] = agent
        bus = PahoBus(url=broker.url, client_id=f"{stack.tag}-agent-{rid}", will=agent_will(rid))
        stack.ctxs.append(await start_service(agent, bus=bus, clock=clock, heartbeat=False))
    return stack, fake, adapters


async def test_cmd_vel_flows_for_a_safe_scene_and_stops_within_t_valid_when_the_broker_dies(
        tmp_path: Path, broker: Any, dds_domain: int) -> None:
    stack, fake, adapters = await _bridge(tmp_path, broker, dds_domain)
    odoms: dict[str, list[Odometry]] = {"go2": [], "svea": []}

    async def on_odom(msg: Message) -> None:
        o = Odometry.from_bytes(msg.payload)
        odoms[o.robot_id].append(o)

    await stack.monitor.subscribe(T.ALL_ODOM, on_odom)
    try:
        # The monitor's copy of a command may be handled after the fake robot (another
        # process, over DDS) has written the cmd_vel it became: wait for both.
        def _moving_on_safe(r: str) -> bool:
            safe = stack.safe_commands(r)
            return fake.moving(r) and bool(safe) and safe[-1].u_safe.v > 0.0

        await stack.wait_for(lambda: _moving_on_safe("go2") and _moving_on_safe("svea"), 30.0,
                             "cmd_vel with v > 0 on DDS and the SAFE command seen for both robots")
        # What the gates got: the robot's odom-frame pose moved into the world frame
        # (odom_to_world), with its ROS stamp on the agent clock and σ from its covariance.
        for rid, y0 in (("go2", 1.0), ("svea", -1.2)):
            first = odoms[rid][0]
            assert (first.x, first.y) == (pytest.approx(0.0, abs=0.05), pytest.approx(y0, abs=0.05))
            assert first.sigma_xy == pytest.approx(0.02) and first.sigma_theta == pytest.approx(0.01)
            assert abs(first.stamp - time.time()) < 30.0
        # The gates verified them from the bridged state: world frame through odom_to_world.
        for rid in ("go2", "svea"):
            safe = stack.safe_commands(rid)
            assert safe and safe[-1].u_safe.v > 0.0
        svea_cmds = fake.commands("svea")
        assert svea_cmds and all(abs(c["omega"]) <= 1.0 for c in svea_cmds)
        t_valid = max(c.T_valid for rid in ("go2", "svea") for c in stack.safe_commands(rid)[-5:])
        await stack.wait_for(lambda: fake.moving("go2") and fake.moving("svea"), 5.0, "both moving")
        killed = time.time()
        broker.stop()
        await stack.wait_for(lambda: fake.stopped("go2") and fake.stopped("svea"), t_valid + 2.0,
                             "zero cmd_vel on DDS for both robots")
        for rid in ("go2", "svea"):
            zero = next(c for c in fake.commands(rid) if c["t"] >= killed and c["v"] == 0.0)
            # It arrived after the fake robot's previous step (a stall of that process on a
            # loaded machine delays only its own receipt, not the robot's command).
            first_zero = zero["t"] - zero["gap"]
            print(f"{rid}: zero cmd_vel on DDS {first_zero - killed:.3f} s after the broker died (T_valid {t_valid:.3f} s)")
            # Watchdog at 20 Hz plus DDS delivery: zero on the robot's side within T_valid.
            assert first_zero - killed <= t_valid + 0.15, (rid, zero, killed, t_valid)
            assert stack.agents[rid].reason == "command_expired" or stack.agents[rid].reason.startswith("directive")
    finally:
        await stack.stop()
        for a in adapters.values():
            a.close()
        fake.stop()


async def test_a_robot_whose_odometry_stops_is_held_and_reported_by_name(
        tmp_path: Path, broker: Any, dds_domain: int) -> None:
    stack, fake, adapters = await _bridge(tmp_path, broker, dds_domain)
    try:
        await stack.wait_for(lambda: fake.moving("svea"), 30.0, "svea moving on cmd_vel")
        svea = adapters["svea"]
        # (A slow start may already have reported a stream the fake had not sent yet.)
        reported_before = svea.counters["silent.odom"]
        silenced = time.time()
        fake.silence_odometry("svea")
        await stack.wait_for(lambda: fake.stopped("svea"), 2.0, "svea at zero velocity")
        # Judged on the agent's send stamps (TwistStamped): the fake robot's receipt time
        # lags behind after a stall of its process (CI on two loaded cores drained a
        # backlog of earlier cmd_vel in one go, 0.55 s after the silence).
        sent = [c for c in fake.commands("svea") if c["sent"] >= silenced]
        held_after = next(c["sent"] for c in sent if c["v"] == 0.0) - silenced
        assert held_after < 1.0, held_after  # the sync gate holds on the missing stream
        await stack.wait_for(lambda: svea.counters["silent.odom"] > reported_before, 4.0,
                             "the adapter reports the silent stream")
        assert svea.reports[-1] == "no odometry on rt/svea/odom after 2.0 s"
        assert svea.counters["silent.odom"] == reported_before + 1
        await asyncio.sleep(1.5)  # and it stays held
        # The last odometry is stamped before `silenced`, and a command lives at most
        # T_valid past its state's stamp (the agent refuses it after), so no motion may be
        # sent later than that, however late the robot takes it.
        t_valid = max(c.T_valid for c in stack.safe_commands("svea"))
        late = [c for c in fake.commands("svea") if c["sent"] > silenced + t_valid]
        assert late and all(c["v"] == 0.0 and c["omega"] == 0.0 for c in late), (t_valid, late[:4])
        assert fake.stopped("svea")
        assert svea.silent_streams() == ["odom"]
    finally:
        await stack.stop()
        for a in adapters.values():
            a.close()
        fake.stop()


def test_the_adapter_never_forwards_motion_before_it_has_heard_the_robot(dds_domain: int) -> None:
    """Fail closed at the adapter itself: no odometry yet → zero on cmd_vel, whatever is asked."""
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from services.agent.ros2 import messages as M
    from services.agent.ros2.agent import ros2_robot
    from services.agent.ros2.dds import COMMAND_QOS
    from services.settings import RobotConfig

    cfg = RobotConfig.model_validate(yaml.safe_load(TEAM.replace("DOMAIN", str(dds_domain)))["robots"]["svea"])
    robot = ros2_robot("svea", cfg, SystemClock())
    dp = DomainParticipant(dds_domain)
    reader = DataReader(dp, Topic(dp, "rt/svea/cmd_vel", M.TwistStamped), qos=COMMAND_QOS)
    time.sleep(0.5)  # discovery
    robot.apply_velocity(0.4, 0.1)
    got: list[Any] = []
    deadline = time.time() + 3.0
    while not got and time.time() < deadline:
        got = [m for m in reader.take(N=10) if isinstance(m, M.TwistStamped)]
        time.sleep(0.02)
    assert got, "no cmd_vel on DDS"
    assert (got[-1].twist.linear.x, got[-1].twist.angular.z) == (0.0, 0.0)
    assert got[-1].header.frame_id == "base_link"
    assert abs(got[-1].header.stamp.sec + got[-1].header.stamp.nanosec * 1e-9 - time.time()) < 2.0
    assert robot.counters["held.no_odom"] == 1
    robot.close()


def test_reachgate_agent_runs_the_ros2_adapter_and_names_the_silent_robot(tmp_path: Path, broker: Any,
                                                                          dds_domain: int) -> None:
    """`reachgate agent --robot svea` with a ros2 team entry: a real process, no robot on DDS."""
    team = tmp_path / "team.yaml"
    team.write_text(TEAM.replace("DOMAIN", str(dds_domain)).replace(
        "odom_to_world: [0.0, -1.2, 0.0]", "odom_to_world: [0.0, -1.2, 0.0]\n      stream_timeout_s: 1.0"))
    cfg = tmp_path / "reachgate.yaml"
    cfg.write_text(f"broker_url: {broker.url}\nteam_file: {team}\n")
    proc = subprocess.Popen([sys.executable, "-m", "shared.cli", "agent", "--robot", "svea", "--config", str(cfg)],
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(6.0)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=10)
    text = out.decode(errors="replace")
    assert "no odometry on rt/svea/odom after 1.0 s" in text, text[-3000:]
    assert "connected to" in text
