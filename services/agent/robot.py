"""The seam between a robot agent and the robot it drives.

The agent (services/agent/) never talks to hardware directly: it reads measurements and
applies velocities through `RobotInterface`. The simulated lab implements it with
simulated platforms; a real Go2 or SVEA adapter implements it with the vendor SDK or a
ROS 2 bridge. Units: metres, radians, seconds, world frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class OdometryReading:
    x: float
    y: float
    theta: float
    v: float
    omega: float
    sigma_xy: float
    sigma_theta: float
    #: When the measurement was taken, on the agent's clock; None: now.
    stamp: float | None = None


@dataclass(frozen=True)
class ImuReading:
    yaw_rate: float
    accel_x: float
    accel_y: float
    #: When the measurement was taken, on the agent's clock; None: now.
    stamp: float | None = None


@dataclass(frozen=True)
class CameraImage:
    """One captured frame: JPEG bytes and its size in pixels."""

    jpeg: bytes
    width: int
    height: int
    camera_id: str = "front"
    #: When the frame was captured, on the agent's clock; None: when it was requested.
    stamp: float | None = None


@runtime_checkable
class RobotInterface(Protocol):
    """What an agent needs from a robot. Reads return the latest measurement, or None
    when the robot has no new one (a bridged robot whose stream is late or silent): the
    agent then publishes nothing for that stream rather than repeat an old value.

    `apply_velocity` is the only actuation path; the agent calls it with (0, 0) whenever
    it has no fresh SAFE command.
    """

    platform: str

    def read_odometry(self) -> OdometryReading | None: ...

    def read_imu(self) -> ImuReading | None: ...

    def capture_frame(self) -> CameraImage | None:
        """A new frame, or None for a camera-less robot / no new frame."""
        ...

    def apply_velocity(self, v: float, omega: float) -> None: ...
