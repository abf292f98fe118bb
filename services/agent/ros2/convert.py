"""ROS 2 messages ↔ the agent's readings, pure (no DDS, no I/O, `receipt` is an argument).

Works on any object with the ROS 2 field layout (attribute access): the cyclonedds IDL
structs of `messages`, the classes `rosbags` deserialises into, or test doubles.

Conventions (REP 103/105): ROS time is (sec, nanosec) since the epoch of the robot's
clock; nav_msgs/Odometry's pose is in `header.frame_id` (odom), its twist in
`child_frame_id` (the body); covariances are row-major 6×6 over (x, y, z, roll, pitch,
yaw). Agent clock = ROS time + `clock_offset_s`. World pose = odom_to_world ∘ odom pose.

σ from covariance: σ_xy = √λ_max of the (x, y) block (the worst direction: the gate's
r_loc is a disc), σ_θ = √var(yaw). An all-zero covariance is ROS for "not filled in":
it means *unknown*, never *exact*, so the configured localisation σ is used; the
configured σ is also a floor under any reported one. A negative variance or a
non-finite value refuses the message (`BadMessage`): it is never repaired.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from services.agent.ros2.settings import Ros2Map
from shared.limits import at_least, at_most, finite


class BadMessage(ValueError):
    """A ROS 2 message the adapter refuses. `reason` is machine-readable."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Se2:
    """A planar rigid transform: p_parent = R(yaw)·p_child + (x, y); θ_parent = θ_child + yaw."""

    x: float
    y: float
    yaw: float

    def apply(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return (self.x + c * x - s * y, self.y + s * x + c * y, wrap(theta + self.yaw))

    def inverse(self) -> Se2:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Se2(-(c * self.x + s * self.y), s * self.x - c * self.y, wrap(-self.yaw))


@dataclass(frozen=True)
class Conversion:
    """What converting one robot's messages needs (from its `Ros2Map` and team entry)."""

    odom_to_world: Se2
    odom_frame: str
    base_frame: str
    imu_frame: str
    camera_frame: str | None
    clock_offset_s: float
    max_clock_skew_s: float
    #: Configured localisation σ: used when the robot reports none, and as a floor.
    sigma_xy: float
    sigma_theta: float
    camera_id: str = "front"
    #: How far the robot's ROS clock may run ahead of the agent's (s, `Ros2Map`).
    max_clock_lead_s: float = 0.0


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# -- time ------------------------------------------------------------------------------


def ros_seconds(stamp: Any) -> float:
    """builtin_interfaces/Time → float seconds."""
    sec, nsec = int(stamp.sec), int(stamp.nanosec)
    if not 0 <= nsec < 1_000_000_000:
        raise BadMessage("bad_stamp", f"nanosec {nsec} outside [0, 1e9)")
    return sec + nsec * 1e-9


def ros_time(t: float) -> tuple[int, int]:
    """Float seconds → (sec, nanosec), nanosec in [0, 1e9) also for negative t."""
    if not math.isfinite(t):
        raise BadMessage("bad_stamp", f"time {t} is not finite")
    ns = round(t * 1e9)
    sec, nsec = divmod(ns, 1_000_000_000)
    return int(sec), int(nsec)


def agent_stamp(stamp: Any, conv: Conversion, receipt: float) -> float:
    """The message's measurement time on the agent's clock, as early as it may be.

    The reach gate bounds the agent's clock against the server's, not the ROS clock: a
    ROS clock ahead of the agent's by δ makes every state look δ younger than it is
    (red-team finding: 60 ms ahead, a 70 ms old state taken for 12 ms). So the stamp is
    moved `max_clock_lead_s` earlier (the lead the integrator vouches for), and a stamp
    ahead of its own receipt by more than that (measured after it arrived) is refused,
    as is one implausibly far from it (another clock); the sync gate's windows are
    tighter still."""
    t = ros_seconds(stamp) + conv.clock_offset_s
    skew = receipt - t
    if not at_most(-skew, conv.max_clock_lead_s):
        raise BadMessage("clock_lead", f"stamp is {-skew:.3f} s after its receipt on the agent clock "
                                       f"(max_clock_lead_s {conv.max_clock_lead_s}; check chrony or clock_offset_s)")
    if not at_most(abs(skew), conv.max_clock_skew_s):
        raise BadMessage("clock_skew", f"stamp is {skew:+.3f} s from its receipt on the agent clock "
                                       f"(max_clock_skew_s {conv.max_clock_skew_s}; check chrony or clock_offset_s)")
    return t - conv.max_clock_lead_s


# -- covariance ------------------------------------------------------------------------


def sigma_from_pose_covariance(cov: Sequence[float], floor_xy: float, floor_theta: float) -> tuple[float, float]:
    """(σ_xy, σ_θ) from a row-major 6×6 pose covariance (see module docstring)."""
    c = [float(v) for v in cov]
    if len(c) != 36:
        raise BadMessage("bad_covariance", f"expected 36 entries, got {len(c)}")
    if not finite(*c):
        raise BadMessage("bad_covariance", "non-finite entry")
    if not any(c):
        return floor_xy, floor_theta
    xx, xy, yx, yy, tt = c[0], c[1], c[6], c[7], c[35]
    if not (at_least(xx, 0.0) and at_least(yy, 0.0) and at_least(tt, 0.0)):
        raise BadMessage("bad_covariance", f"negative variance (xx {xx}, yy {yy}, yaw {tt})")
    off = 0.5 * (xy + yx)
    half = 0.5 * (xx + yy)
    lam_max = half + math.sqrt(max(0.0, (0.5 * (xx - yy)) ** 2 + off * off))
    return max(math.sqrt(lam_max), floor_xy), max(math.sqrt(tt), floor_theta)


def pose_covariance(sigma_xy: float, sigma_theta: float) -> list[float]:
    """A diagonal 6×6 covariance with these σ (z/roll/pitch left 0: unused in the plane)."""
    cov = [0.0] * 36
    cov[0] = cov[7] = sigma_xy * sigma_xy
    cov[35] = sigma_theta * sigma_theta
    return cov


# -- orientation -----------------------------------------------------------------------


def yaw_from_quaternion(q: Any) -> float:
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = x * x + y * y + z * z + w * w
    if not at_most(abs(n - 1.0), 1e-3):
        raise BadMessage("bad_orientation", f"quaternion norm² {n} is not 1")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by `yaw` about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


# -- messages → readings ---------------------------------------------------------------


def _frame(actual: str, expected: str | None, what: str) -> None:
    if actual != expected:
        raise BadMessage("frame_mismatch", f"{what} is {actual!r}, configured {expected!r}")


def _finite(*values: float) -> None:
    if not finite(*values):
        raise BadMessage("non_finite", f"non-finite value in {values}")


def odometry_reading(msg: Any, conv: Conversion, receipt: float) -> OdometryReading:
    """nav_msgs/Odometry (odom frame, body twist) → world-frame `OdometryReading`."""
    _frame(str(msg.header.frame_id), conv.odom_frame, "header.frame_id")
    _frame(str(msg.child_frame_id), conv.base_frame, "child_frame_id")
    stamp = agent_stamp(msg.header.stamp, conv, receipt)
    p = msg.pose.pose.position
    px, py = float(p.x), float(p.y)
    vx, wz = float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z)
    _finite(px, py, vx, wz)
    theta = yaw_from_quaternion(msg.pose.pose.orientation)
    x, y, th = conv.odom_to_world.apply(px, py, theta)
    sxy, sth = sigma_from_pose_covariance(msg.pose.covariance, conv.sigma_xy, conv.sigma_theta)
    return OdometryReading(x=x, y=y, theta=th, v=vx, omega=wz, sigma_xy=sxy, sigma_theta=sth, stamp=stamp)


def imu_reading(msg: Any, conv: Conversion, receipt: float) -> ImuReading:
    """sensor_msgs/Imu (IMU frame aligned with the body, REP 145) → `ImuReading`."""
    _frame(str(msg.header.frame_id), conv.imu_frame, "header.frame_id")
    stamp = agent_stamp(msg.header.stamp, conv, receipt)
    wz = float(msg.angular_velocity.z)
    ax, ay = float(msg.linear_acceleration.x), float(msg.linear_acceleration.y)
    _finite(wz, ax, ay)
    return ImuReading(yaw_rate=wz, accel_x=ax, accel_y=ay, stamp=stamp)


def jpeg_size(data: bytes) -> tuple[int, int]:
    """(width, height) from a JPEG's start-of-frame marker; BadMessage when it has none."""
    if data[:2] != b"\xff\xd8":
        raise BadMessage("not_jpeg", "no JPEG start-of-image marker")
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            raise BadMessage("not_jpeg", f"corrupt marker at byte {i}")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        length = int.from_bytes(data[i + 2:i + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            h = int.from_bytes(data[i + 5:i + 7], "big")
            w = int.from_bytes(data[i + 7:i + 9], "big")
            if w <= 0 or h <= 0:
                raise BadMessage("not_jpeg", f"frame size {w}x{h}")
            return w, h
        i += 2 + length
    raise BadMessage("not_jpeg", "no start-of-frame marker")


def camera_image(msg: Any, conv: Conversion, receipt: float) -> CameraImage:
    """sensor_msgs/CompressedImage (JPEG) → `CameraImage` stamped on the agent clock."""
    _frame(str(msg.header.frame_id), conv.camera_frame, "header.frame_id")
    fmt = str(msg.format).lower()
    if "jpeg" not in fmt and "jpg" not in fmt:
        raise BadMessage("not_jpeg", f"format {msg.format!r}: reachgate's scene gate reads JPEG")
    stamp = agent_stamp(msg.header.stamp, conv, receipt)
    data = bytes(msg.data)
    w, h = jpeg_size(data)
    return CameraImage(jpeg=data, width=w, height=h, camera_id=conv.camera_id, stamp=stamp)


# -- agent → ROS 2 ---------------------------------------------------------------------


@dataclass(frozen=True)
class TwistCommand:
    """The fields of a cmd_vel message: body-frame linear.x and angular.z."""

    linear_x: float
    angular_z: float
    #: ROS time for TwistStamped (agent clock − offset).
    stamp: tuple[int, int]
    frame_id: str


def twist_command(v: float, omega: float, now: float, conv: Conversion) -> TwistCommand:
    _finite(v, omega)
    return TwistCommand(linear_x=v, angular_z=omega, stamp=ros_time(now - conv.clock_offset_s),
                        frame_id=conv.base_frame)


def odom_pose(world_pose: tuple[float, float, float], conv: Conversion) -> tuple[float, float, float]:
    """A world pose in the robot's odom frame (what its odometry would report)."""
    return conv.odom_to_world.inverse().apply(*world_pose)


def conversion(ros: Ros2Map, *, sigma_xy: float, sigma_theta: float, camera_id: str = "front") -> Conversion:
    """The conversion of one robot's messages, from its topic map and localisation σ."""
    return Conversion(
        odom_to_world=Se2(*ros.odom_to_world), odom_frame=ros.odom.frame_id, base_frame=ros.odom.child_frame_id,
        imu_frame=ros.imu.frame_id, camera_frame=ros.camera.frame_id if ros.camera else None,
        clock_offset_s=ros.clock_offset_s, max_clock_skew_s=ros.max_clock_skew_s,
        max_clock_lead_s=ros.max_clock_lead_s, sigma_xy=sigma_xy, sigma_theta=sigma_theta, camera_id=camera_id)
