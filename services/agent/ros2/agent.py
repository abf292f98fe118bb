"""`reachgate agent --robot ID` for a robot whose team-file adapter is `ros2`.

The agent process of a ROS 2 robot: `RobotAgent` (guard, watchdog, telemetry) over the
robot-side paho transport with the robot's own broker account, driving a `Ros2Robot`.
"""

from __future__ import annotations

import asyncio

from services.agent.ros2.convert import conversion
from services.agent.ros2.settings import Ros2Map
from services.agent.service import RobotAgent, agent_will
from services.agent.transport import PahoBus
from services.settings import RobotConfig, Settings
from shared.bus.mqtt import BrokerTls
from shared.clock import Clock, SystemClock
from shared.logs import configure_logging
from shared.runtime import serve_forever


def ros2_robot(robot_id: str, config: RobotConfig, clock: Clock):  # -> Ros2Robot (cyclonedds is optional)
    """The adapter for one team-file robot. Raises ValueError when its adapter is not ros2."""
    if not isinstance(config.adapter, Ros2Map):
        raise ValueError(f"robots.{robot_id}.adapter: expected kind ros2, got {config.adapter.kind}")
    try:
        # lazy-import: cyclonedds (extra ros2)
        from services.agent.ros2.dds import Ros2Robot
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ValueError("the ros2 adapter needs the cyclonedds binding: pip install 'reachgate[ros2]'") from exc
    conv = conversion(config.adapter, sigma_xy=config.localisation.sigma_xy,
                      sigma_theta=config.localisation.sigma_theta)
    return Ros2Robot(robot_id, config.adapter, conv, clock, platform=config.platform)


def broker_login(robot_id: str, settings: Settings) -> tuple[str | None, str | None]:
    """The robot's own account when the team file gives one, else the settings' account."""
    creds = settings.robots[robot_id].credentials
    if creds is not None:
        return creds.username, creds.password()
    password = settings.mqtt_password.get_secret_value() if settings.mqtt_password else None
    return settings.mqtt_username, password


def serve_ros2_agent(robot_id: str, settings: Settings) -> int:

    configure_logging(settings.log_level)
    clock = SystemClock()
    config = settings.robots[robot_id]
    username, password = broker_login(robot_id, settings)
    robot = ros2_robot(robot_id, config, clock)
    agent = RobotAgent(robot_id, robot, config)
    tls = BrokerTls.configured(settings.mqtt_ca_file, settings.mqtt_cert_file, settings.mqtt_key_file)
    bus = PahoBus(url=settings.broker_url, client_id=f"reachgate-agent-{robot_id}", will=agent_will(robot_id),
                  username=username, password=password, tls=tls, max_payload=settings.max_payload)
    try:
        asyncio.run(serve_forever([(agent, bus)], clock, instance=robot_id))  # health per robot
    finally:
        robot.close()
    return 0
