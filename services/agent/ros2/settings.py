"""The ROS 2 topic map of one robot: what the adapter subscribes to and publishes.

Names are ROS 2 names (`/svea/odom`); on DDS they carry the `rt` prefix
(`rt/svea/odom`), the ROS 2 convention (see `dds_topic`). Frames follow REP 105:
odometry is `odom_frame` → `base_frame`, and `odom_to_world` places the robot's odom
frame in reachgate's world frame (x, y in metres, yaw in radians).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

_TOPIC = r"^/?[A-Za-z_~][A-Za-z0-9_/~{}]*$"


def dds_topic(ros_name: str) -> str:
    """The DDS topic of a ROS 2 topic: `rt` + the fully qualified name."""
    return "rt/" + ros_name.lstrip("/")


class Stream(BaseModel):
    """One subscribed stream."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    topic: str = Field(pattern=_TOPIC)
    #: Header frame_id every message must carry; a message in another frame is refused.
    frame_id: str = Field(min_length=1)
    #: Nominal publication rate (Hz): documentation of the robot's side and what the
    #: replay expects; the adapter does not resample.
    rate_hz: float = Field(gt=0)


class OdomStream(Stream):
    #: child_frame_id of nav_msgs/Odometry: the body frame its twist is expressed in.
    child_frame_id: str = "base_link"


class CmdVel(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    topic: str = Field(pattern=_TOPIC)
    #: geometry_msgs Twist (most bases) or TwistStamped (ROS 2 Jazzy's default for
    #: diff-drive controllers); TwistStamped carries the agent's stamp in ROS time.
    type: Literal["Twist", "TwistStamped"] = "Twist"
    frame_id: str = "base_link"


class Ros2Map(BaseModel):
    """One robot's ROS 2 wiring (`adapter: {kind: ros2, ...}` in the team file)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: Literal["ros2"] = "ros2"
    #: DDS domain (ROS_DOMAIN_ID).
    domain_id: int = Field(0, ge=0, le=232)
    odom: OdomStream
    imu: Stream
    #: Camera robots only: sensor_msgs/CompressedImage carrying JPEG.
    camera: Stream | None = None
    cmd_vel: CmdVel
    #: Pose of the robot's odom frame in the world frame: (x, y, yaw).
    odom_to_world: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: A stream silent this long (s, agent clock) is reported by name and the robot is
    #: kept stopped until it is back.
    stream_timeout_s: float = Field(2.0, gt=0)
    #: ROS time + offset = agent clock (s). 0 when both are chrony-synchronised.
    clock_offset_s: float = 0.0
    #: A message whose converted stamp is further than this from its receipt time (s) is
    #: refused: a robot on another clock (simulated time, unsynchronised) is caught here,
    #: by name, instead of as sync-gate holds.
    max_clock_skew_s: float = Field(0.5, gt=0)
    #: How far the ROS clock may run ahead of the agent's (s): stamps are taken this much
    #: earlier, and one further ahead of its receipt is refused (`clock_lead`). 0 when ROS
    #: and the agent share a host clock (the default: a stamp after its own receipt is then
    #: refused by name); a few ms for two chrony-synchronised hosts.
    max_clock_lead_s: float = Field(0.0, ge=0, lt=0.5)

    @field_validator("odom_to_world")
    @classmethod
    def _finite(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        import math

        if not all(math.isfinite(x) for x in v):
            raise ValueError(f"expected three finite numbers (x, y, yaw), got {v}")
        return v

    def streams(self) -> dict[str, Stream]:
        """Subscribed streams by agent stream name."""
        out: dict[str, Stream] = {"odom": self.odom, "imu": self.imu}
        if self.camera is not None:
            out["camera"] = self.camera
        return out
