"""Robot-side telemetry: what the robot agents publish.

Units: metres, radians, seconds, m/s, rad/s. `stamp` is the time the measurement was
taken on the robot's clock (which the deployment keeps synchronised with the server,
e.g. chrony); `seq` increases by one per message of the stream and lets the sync gate
reject duplicates and out-of-order deliveries.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator

from contracts._base import Contract, FiniteFloat, StrictBool, StrictInt

RobotId = str


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("must be a finite number")
    return value


class Odometry(Contract):
    """Pose and body velocity estimate in the world frame."""

    schema_name = "odometry"
    robot_id: RobotId = Field(min_length=1, max_length=64, pattern=r"^[a-z0-9_\-]+$")
    seq: StrictInt = Field(ge=0)
    stamp: FiniteFloat
    x: FiniteFloat
    y: FiniteFloat
    theta: FiniteFloat
    v: FiniteFloat
    omega: FiniteFloat
    #: One-sigma position and heading uncertainty of the localisation estimate.
    sigma_xy: FiniteFloat = Field(default=0.02, ge=0.0)
    sigma_theta: FiniteFloat = Field(default=0.01, ge=0.0)

    _check = field_validator("stamp", "x", "y", "theta", "v", "omega")(_finite)


class Imu(Contract):
    """Planar IMU summary: yaw rate and body-frame accelerations."""

    schema_name = "imu"
    robot_id: RobotId = Field(min_length=1, max_length=64, pattern=r"^[a-z0-9_\-]+$")
    seq: StrictInt = Field(ge=0)
    stamp: FiniteFloat
    yaw_rate: FiniteFloat
    accel_x: FiniteFloat = 0.0
    accel_y: FiniteFloat = 0.0

    _check = field_validator("stamp", "yaw_rate", "accel_x", "accel_y")(_finite)


class RobotState(Contract):
    """Platform status: mode, battery, and the last command the robot applied."""

    schema_name = "robot_state"
    robot_id: RobotId = Field(min_length=1, max_length=64, pattern=r"^[a-z0-9_\-]+$")
    seq: StrictInt = Field(ge=0)
    stamp: FiniteFloat
    platform: Literal["go2", "svea", "generic"] = "generic"
    mode: Literal["idle", "active", "stopped", "estop"] = "active"
    battery: FiniteFloat = Field(default=1.0, ge=0.0, le=1.0)
    last_cmd_seq: StrictInt = Field(default=-1, ge=-1)
    #: Velocity the robot is applying right now (after the agent's freshness checks).
    applied_v: FiniteFloat = 0.0
    applied_omega: FiniteFloat = 0.0
    #: Clock echo: t_k (server clock) of the last command packet received, and when it
    #: was received on this robot's clock. With the stamps of the telemetry they bound
    #: the robot's clock offset from both sides (services/reach/clock_offset.py).
    last_cmd_t_k: FiniteFloat | None = None
    last_cmd_received: FiniteFloat | None = None
    #: cycle_id of the newest SAFE command this robot applied: it never applies an older
    #: one again (its guard orders packets by (epoch, seq)), so the reach gate's ledger
    #: may forget this robot's commands approved in earlier cycles.
    last_applied_cycle: StrictInt | None = Field(default=None, ge=0)
    #: The robot's clock epoch: it changes whenever its wall clock was stepped (the
    #: agent sees it against its monotonic clock) or the agent restarted. Offset
    #: observations of an earlier epoch say nothing of the clock now: the reach gate
    #: starts its estimate again (and holds the robot until it has one).
    clock_epoch: StrictInt = Field(default=0, ge=0)

    _check = field_validator("stamp")(_finite)

    @field_validator("last_cmd_t_k", "last_cmd_received")
    @classmethod
    def _finite_echo(cls, value: float | None) -> float | None:
        return None if value is None else _finite(value)


class CameraFrameHeader(Contract):
    """Header of one camera frame; the JPEG bytes travel next to it, never inside JSON.

    On the wire a frame is `contracts.frames.encode_frame(header, jpeg)`.
    """

    schema_name = "camera_frame_header"
    robot_id: RobotId = Field(min_length=1, max_length=64, pattern=r"^[a-z0-9_\-]+$")
    camera_id: str = "front"
    seq: StrictInt = Field(ge=0)
    stamp: FiniteFloat
    width: StrictInt = Field(gt=0, le=8192)
    height: StrictInt = Field(gt=0, le=8192)
    encoding: Literal["jpeg"] = "jpeg"
    #: Set by the sync gate when it republishes the frame of an admitted packet.
    cycle_id: StrictInt | None = None

    _check = field_validator("stamp")(_finite)


class AgentStatus(Contract):
    """Robot agent liveness and what it is doing (also its MQTT Last Will)."""

    schema_name = "agent_status"
    robot_id: RobotId
    stamp: FiniteFloat
    online: StrictBool
    applying: Literal["command", "zero_velocity"] = "zero_velocity"
    reason: str = ""
    last_cmd_seq: StrictInt = -1
