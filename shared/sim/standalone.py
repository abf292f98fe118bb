"""A simulated robot for a stand-alone agent process (`reachgate agent --sim`).

Each agent process of `reachgate up` owns a private copy of the scenario world that
contains only its own robot (the other robots live in their own processes), stepped in
real time from the agent's clock. The camera robot renders the lab from its true pose;
the server sees it only through the agent's messages, as with real hardware.
"""

from __future__ import annotations

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from shared.clock import Clock
from shared.sim.robots import SimulatedRobot
from shared.sim.scenario import load_scenario
from shared.sim.world import World


class StandaloneSimRobot:
    def __init__(self, scenario: str, robot_id: str, clock: Clock, *, step_s: float = 0.005) -> None:
        sc = load_scenario(scenario)
        mine = [r for r in sc.robots if r.id == robot_id]
        if not mine:
            raise ValueError(f"--robot: scenario {sc.name} has no robot {robot_id!r} "
                             f"(robots: {', '.join(r.id for r in sc.robots)})")
        self.world = World(sc.model_copy(update={"robots": mine}))
        self.robot = SimulatedRobot(self.world, robot_id)
        self.platform = self.robot.platform
        self.clock = clock
        self.t0 = clock.now()
        self.step_s = step_s

    def _sync(self) -> None:
        t = self.clock.now() - self.t0
        if t > self.world.now:
            self.world.step_to(t)

    async def run(self) -> None:
        while True:
            self._sync()
            await self.clock.sleep(self.step_s)

    def read_odometry(self) -> OdometryReading:
        self._sync()
        return self.robot.read_odometry()

    def read_imu(self) -> ImuReading:
        self._sync()
        return self.robot.read_imu()

    def capture_frame(self) -> CameraImage | None:
        self._sync()
        return self.robot.capture_frame()

    def apply_velocity(self, v: float, omega: float) -> None:
        self._sync()
        self.robot.apply_velocity(v, omega)


__all__ = ["StandaloneSimRobot"]
