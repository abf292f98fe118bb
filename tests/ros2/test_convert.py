"""ROS 2 ↔ agent conversion, both ways, without DDS (plain objects with the ROS 2 layout)."""

from __future__ import annotations

import math
import random
from types import SimpleNamespace as NS

import pytest

from services.agent.ros2.convert import (
    BadMessage,
    Conversion,
    Se2,
    camera_image,
    imu_reading,
    jpeg_size,
    odom_pose,
    odometry_reading,
    pose_covariance,
    quaternion_from_yaw,
    ros_seconds,
    ros_time,
    sigma_from_pose_covariance,
    twist_command,
)
from tests.fakes.robots import grey_jpeg

CONV = Conversion(odom_to_world=Se2(2.0, -1.0, 0.7), odom_frame="odom", base_frame="base_link",
                  imu_frame="imu_link", camera_frame="camera_front", clock_offset_s=0.0,
                  max_clock_skew_s=0.5, sigma_xy=0.01, sigma_theta=0.005)


def stamp(t: float) -> NS:
    sec, nsec = ros_time(t)
    return NS(sec=sec, nanosec=nsec)


def odometry(t: float, pose: tuple[float, float, float], *, v: float = 0.0, omega: float = 0.0,
             cov: list[float] | None = None, frame: str = "odom", child: str = "base_link") -> NS:
    qx, qy, qz, qw = quaternion_from_yaw(pose[2])
    return NS(header=NS(stamp=stamp(t), frame_id=frame), child_frame_id=child,
              pose=NS(pose=NS(position=NS(x=pose[0], y=pose[1], z=0.0), orientation=NS(x=qx, y=qy, z=qz, w=qw)),
                      covariance=cov if cov is not None else pose_covariance(0.05, 0.02)),
              twist=NS(twist=NS(linear=NS(x=v, y=0.0, z=0.0), angular=NS(x=0.0, y=0.0, z=omega))))


def test_ros_time_round_trips_to_the_nanosecond_and_keeps_nanosec_in_range() -> None:
    for t in (0.0, 1.5, 1765826400.123456789, -0.25, -3.000000001):
        sec, nsec = ros_time(t)
        assert 0 <= nsec < 1_000_000_000
        assert ros_seconds(NS(sec=sec, nanosec=nsec)) == pytest.approx(t, abs=2e-7 if abs(t) > 1e6 else 1e-9)
    with pytest.raises(BadMessage, match="bad_stamp"):
        ros_seconds(NS(sec=1, nanosec=1_000_000_000))
    with pytest.raises(BadMessage, match="bad_stamp"):
        ros_time(float("nan"))


def test_a_world_pose_survives_odom_frame_and_message_and_back() -> None:
    rng = random.Random(3)
    for _ in range(200):
        conv = Conversion(**{**CONV.__dict__, "odom_to_world": Se2(rng.uniform(-5, 5), rng.uniform(-5, 5),
                                                                     rng.uniform(-math.pi, math.pi))})
        world = (rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-math.pi, math.pi))
        msg = odometry(100.0, odom_pose(world, conv), v=0.3, omega=-0.2)
        r = odometry_reading(msg, conv, receipt=100.01)
        assert (r.x, r.y) == pytest.approx(world[:2], abs=1e-9)
        assert math.remainder(r.theta - world[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        assert (r.v, r.omega) == (0.3, -0.2)  # body-frame twist: unchanged by the frame transform
        assert r.stamp == pytest.approx(100.0)


def test_the_odom_to_world_transform_is_applied_not_ignored() -> None:
    r = odometry_reading(odometry(5.0, (1.0, 0.0, 0.0)), CONV, receipt=5.0)
    # odom (1, 0) rotated by 0.7 rad and shifted by (2, -1).
    assert (r.x, r.y, r.theta) == pytest.approx((2.0 + math.cos(0.7), -1.0 + math.sin(0.7), 0.7))


def test_covariance_becomes_the_worst_direction_sigma_with_the_configured_floor() -> None:
    assert sigma_from_pose_covariance(pose_covariance(0.05, 0.02), 0.01, 0.005) == pytest.approx((0.05, 0.02))
    cov = pose_covariance(0.0, 0.02)
    cov[0], cov[1], cov[6], cov[7] = 0.0025, 0.002, 0.002, 0.0025  # correlated: λ_max = 0.0045
    sxy, _ = sigma_from_pose_covariance(cov, 0.01, 0.005)
    assert sxy == pytest.approx(math.sqrt(0.0045))
    # Reported tighter than the team file allows: the floor wins.
    assert sigma_from_pose_covariance(pose_covariance(0.001, 0.0001), 0.01, 0.005) == (0.01, 0.005)
    # All-zero covariance is "unknown" in ROS: the configured σ, never zero.
    assert sigma_from_pose_covariance([0.0] * 36, 0.03, 0.02) == (0.03, 0.02)


@pytest.mark.parametrize("fault", ["negative", "nan", "short"])
def test_a_bad_covariance_refuses_the_message(fault: str) -> None:
    cov = pose_covariance(0.05, 0.02)
    if fault == "negative":
        cov[7] = -0.01
    elif fault == "nan":
        cov[35] = float("nan")
    else:
        cov = cov[:9]
    with pytest.raises(BadMessage) as exc:
        odometry_reading(odometry(1.0, (0, 0, 0), cov=cov), CONV, receipt=1.0)
    assert exc.value.reason == "bad_covariance"


@pytest.mark.parametrize(("frame", "child"), [("map", "base_link"), ("odom", "base_footprint")])
def test_odometry_in_another_frame_is_refused(frame: str, child: str) -> None:
    with pytest.raises(BadMessage) as exc:
        odometry_reading(odometry(1.0, (0, 0, 0), frame=frame, child=child), CONV, receipt=1.0)
    assert exc.value.reason == "frame_mismatch"


def test_stamps_move_to_the_agent_clock_and_a_skewed_clock_is_refused() -> None:
    conv = Conversion(**{**CONV.__dict__, "clock_offset_s": 1000.0})
    assert odometry_reading(odometry(5.0, (0, 0, 0)), conv, receipt=1005.1).stamp == pytest.approx(1005.0)
    for receipt, reason in ((1005.6, "clock_skew"), (1004.4, "clock_lead"), (1004.999, "clock_lead")):
        # 0.6 s late: another clock; measured 0.6 s or 1 ms after its own receipt: the ROS
        # clock runs ahead of the agent's, and every state would look younger than it is.
        with pytest.raises(BadMessage) as exc:
            odometry_reading(odometry(5.0, (0, 0, 0)), conv, receipt=receipt)
        assert exc.value.reason == reason
    with pytest.raises(BadMessage, match="clock_"):
        odometry_reading(odometry(5.0, (0, 0, 0)), conv, receipt=float("nan"))
    # Two hosts vouched to within 5 ms: accepted, and taken 5 ms earlier (as old as it may be).
    led = Conversion(**{**conv.__dict__, "max_clock_lead_s": 0.005})
    assert odometry_reading(odometry(5.0, (0, 0, 0)), led, receipt=1004.999).stamp == pytest.approx(1004.995)


def test_non_finite_pose_or_twist_and_a_broken_quaternion_are_refused() -> None:
    with pytest.raises(BadMessage, match="non_finite"):
        odometry_reading(odometry(1.0, (float("nan"), 0, 0)), CONV, receipt=1.0)
    msg = odometry(1.0, (0, 0, 0))
    msg.pose.pose.orientation = NS(x=0.0, y=0.0, z=0.0, w=0.0)
    with pytest.raises(BadMessage, match="bad_orientation"):
        odometry_reading(msg, CONV, receipt=1.0)


def test_imu_yaw_rate_and_accelerations() -> None:
    msg = NS(header=NS(stamp=stamp(2.0), frame_id="imu_link"), angular_velocity=NS(x=0.0, y=0.0, z=0.3),
             linear_acceleration=NS(x=0.1, y=-0.2, z=9.81))
    r = imu_reading(msg, CONV, receipt=2.0)
    assert (r.yaw_rate, r.accel_x, r.accel_y, r.stamp) == pytest.approx((0.3, 0.1, -0.2, 2.0))
    msg.header.frame_id = "base_link"
    with pytest.raises(BadMessage, match="frame_mismatch"):
        imu_reading(msg, CONV, receipt=2.0)


def test_compressed_jpeg_becomes_a_camera_image_with_its_pixel_size() -> None:
    jpeg = grey_jpeg(640, 480)
    assert jpeg_size(jpeg) == (640, 480)
    msg = NS(header=NS(stamp=stamp(3.0), frame_id="camera_front"), format="bgr8; jpeg compressed bgr8",
             data=list(jpeg))
    img = camera_image(msg, CONV, receipt=3.02)
    assert (img.width, img.height, img.stamp, img.jpeg) == (640, 480, pytest.approx(3.0), jpeg)
    for bad in (NS(**{**msg.__dict__, "format": "png"}), NS(**{**msg.__dict__, "data": list(b"\x89PNG....")}),
                NS(**{**msg.__dict__, "data": list(jpeg[:20])})):
        with pytest.raises(BadMessage, match="not_jpeg"):
            camera_image(bad, CONV, receipt=3.0)


def test_cmd_vel_carries_the_command_and_the_robot_clock_stamp() -> None:
    conv = Conversion(**{**CONV.__dict__, "clock_offset_s": 10.0})
    cmd = twist_command(0.4, -0.1, 110.5, conv)
    assert (cmd.linear_x, cmd.angular_z, cmd.frame_id) == (0.4, -0.1, "base_link")
    assert cmd.stamp == (100, 500_000_000)
    with pytest.raises(BadMessage):
        twist_command(float("nan"), 0.0, 1.0, conv)


def test_the_idl_types_serialise_exactly_like_ros2_cdr() -> None:
    """cyclonedds' bytes for our IDL structs equal rosbags' ROS 2 CDR of the same message,
    so a real ROS 2 node reads them (and vice versa)."""
    pytest.importorskip("cyclonedds", reason="cyclonedds is not installed: pip install -e '.[ros2]'")
    pytest.importorskip("rosbags", reason="rosbags is not installed: pip install -e '.[ros2]'")
    import numpy as np
    from rosbags.typesys import Stores, get_typestore

    from services.agent.ros2 import messages as M

    ts = get_typestore(Stores.ROS2_HUMBLE)
    R = ts.types
    cov = pose_covariance(0.05, 0.02)
    ours = M.Odometry(header=M.header((7, 5), "odom"), child_frame_id="base_link",
                      pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=1.0, y=2.0),
                                                            orientation=M.Quaternion(z=0.1, w=0.995)),
                                                covariance=cov),
                      twist=M.TwistWithCovariance(twist=M.Twist(linear=M.Vector3(x=0.3),
                                                                angular=M.Vector3(z=-0.2))))
    theirs = R["nav_msgs/msg/Odometry"](
        header=R["std_msgs/msg/Header"](stamp=R["builtin_interfaces/msg/Time"](sec=7, nanosec=5), frame_id="odom"),
        child_frame_id="base_link",
        pose=R["geometry_msgs/msg/PoseWithCovariance"](
            pose=R["geometry_msgs/msg/Pose"](position=R["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0),
                                             orientation=R["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.1, w=0.995)),
            covariance=np.array(cov)),
        twist=R["geometry_msgs/msg/TwistWithCovariance"](
            twist=R["geometry_msgs/msg/Twist"](linear=R["geometry_msgs/msg/Vector3"](x=0.3, y=0.0, z=0.0),
                                               angular=R["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-0.2)),
            covariance=np.zeros(36)))
    assert bytes(ours.serialize()) == bytes(ts.serialize_cdr(theirs, "nav_msgs/msg/Odometry"))
    img = M.CompressedImage(header=M.header((1, 2), "camera_front"), format="jpeg", data=list(b"\xff\xd8abc"))
    theirs_img = R["sensor_msgs/msg/CompressedImage"](
        header=R["std_msgs/msg/Header"](stamp=R["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                                        frame_id="camera_front"),
        format="jpeg", data=np.frombuffer(b"\xff\xd8abc", dtype=np.uint8))
    assert bytes(img.serialize()) == bytes(ts.serialize_cdr(theirs_img, "sensor_msgs/msg/CompressedImage"))
