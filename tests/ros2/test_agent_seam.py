"""The agent side of the seam a bridged robot needs: readings carry their own stamp, and
"nothing new" publishes nothing (an old pose is never republished as fresh)."""

from __future__ import annotations

from contracts import Imu, Odometry
from contracts import topics as T
from services.agent.robot import ImuReading, OdometryReading
from services.agent.service import RobotAgent
from services.settings import RobotConfig
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import start_service, stop_service


class OneShotRobot:
    """Delivers one odometry and one IMU reading (stamped 0.02 s before it is read), then
    nothing: a bridged robot whose streams went quiet."""

    platform = "svea"

    def __init__(self) -> None:
        self.odom: list[OdometryReading] = [OdometryReading(1.0, 2.0, 0.1, 0.0, 0.0, 0.02, 0.01, stamp=9.98)]
        self.imu: list[ImuReading] = [ImuReading(0.0, 0.0, 0.0, stamp=9.98)]
        self.applied: list[tuple[float, float]] = []

    def read_odometry(self) -> OdometryReading | None:
        return self.odom.pop() if self.odom else None

    def read_imu(self) -> ImuReading | None:
        return self.imu.pop() if self.imu else None

    def capture_frame(self) -> None:
        return None

    def apply_velocity(self, v: float, omega: float) -> None:
        self.applied.append((v, omega))


async def test_a_bridged_reading_keeps_its_stamp_and_silence_publishes_nothing() -> None:
    clock = SimClock(10.0)
    broker = MemoryBroker()
    seen: dict[str, list[bytes]] = {"odom": [], "imu": []}

    async def on_odom(msg: Message) -> None:
        seen["odom"].append(msg.payload)

    async def on_imu(msg: Message) -> None:
        seen["imu"].append(msg.payload)

    monitor = broker.client("monitor")
    await monitor.start()
    await monitor.subscribe(T.odom("svea"), on_odom)
    await monitor.subscribe(T.imu("svea"), on_imu)
    robot = OneShotRobot()
    ctx = await start_service(RobotAgent("svea", robot, RobotConfig(platform="svea")), bus=broker.client("agent"),
                              clock=clock, heartbeat=False)
    try:
        for k in range(1, 50):  # one simulated second
            await broker.settle()
            clock.advance_to(10.0 + k * 0.02)
        await broker.settle()
    finally:
        await stop_service(ctx)
        await monitor.close()
    assert len(seen["odom"]) == 1 and len(seen["imu"]) == 1
    odom = Odometry.from_bytes(seen["odom"][0])
    assert (odom.stamp, odom.x, odom.y) == (9.98, 1.0, 2.0)  # the measurement's time, not the publish time
    assert Imu.from_bytes(seen["imu"][0]).stamp == 9.98
    assert robot.applied and all(a == (0.0, 0.0) for a in robot.applied)
