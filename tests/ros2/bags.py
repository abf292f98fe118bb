"""Write small rosbag2 recordings of a Go2 and an SVEA with `rosbags` (test data, made here)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from services.agent.ros2.convert import pose_covariance, quaternion_from_yaw, ros_time
from tests.fakes.robots import grey_jpeg

TOPIC_MAP = """
robots:
  go2:
    odom: {topic: /go2/odom, frame_id: odom, child_frame_id: base_link, rate_hz: 50}
    imu: {topic: /go2/imu, frame_id: imu_link, rate_hz: 50}
    camera: {topic: /go2/camera/compressed, frame_id: camera_front, rate_hz: 10}
    cmd_vel: {topic: /go2/cmd_vel}
    odom_to_world: [0.0, 1.0, 0.0]
  svea:
    odom: {topic: /svea/odom, frame_id: odom, child_frame_id: base_link, rate_hz: 50}
    imu: {topic: /svea/imu, frame_id: imu_link, rate_hz: 50}
    cmd_vel: {topic: /svea/cmd_vel, type: TwistStamped}
    odom_to_world: [0.0, -1.2, 0.0]
"""


def write_lab_bag(path: Path, *, seconds: float = 3.0, storage: str = "mcap", t0: float = 1_765_800_000.0,
                  v: float = 0.3, odom_frame: dict[str, str] | None = None, silent_after: dict[str, float] | None = None,
                  log_delay: float = 0.004) -> Path:
    """Both robots drive straight at `v` in their odom frames; odometry + IMU at 50 Hz,
    the Go2's JPEG at 10 Hz. `odom_frame` overrides a robot's header frame (a miswired
    robot); `silent_after` stops a robot's odometry after that many seconds."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    R = ts.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    odom_frame = odom_frame or {}
    silent_after = silent_after or {}

    def stamp(t: float) -> Any:
        sec, nsec = ros_time(t)
        return R["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def header(t: float, frame: str) -> Any:
        return R["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame)

    def vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return R["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for rid in ("go2", "svea"):
            conns[(rid, "odom")] = w.add_connection(f"/{rid}/odom", "nav_msgs/msg/Odometry", typestore=ts)
            conns[(rid, "imu")] = w.add_connection(f"/{rid}/imu", "sensor_msgs/msg/Imu", typestore=ts)
        conns[("go2", "camera")] = w.add_connection("/go2/camera/compressed", "sensor_msgs/msg/CompressedImage",
                                                    typestore=ts)
        n = int(seconds * 50)
        for k in range(n):
            t = t0 + k / 50.0
            for rid in ("go2", "svea"):
                x = v * (k / 50.0)
                qx, qy, qz, qw = quaternion_from_yaw(0.0)
                if k / 50.0 < silent_after.get(rid, math.inf):
                    odom = R["nav_msgs/msg/Odometry"](
                        header=header(t, odom_frame.get(rid, "odom")), child_frame_id="base_link",
                        pose=R["geometry_msgs/msg/PoseWithCovariance"](
                            pose=R["geometry_msgs/msg/Pose"](
                                position=R["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                                orientation=R["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)),
                            covariance=np.array(pose_covariance(0.02, 0.01))),
                        twist=R["geometry_msgs/msg/TwistWithCovariance"](
                            twist=R["geometry_msgs/msg/Twist"](linear=vec(v), angular=vec()),
                            covariance=np.zeros(36)))
                    w.write(conns[(rid, "odom")], int((t + log_delay) * 1e9),
                            ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
                imu = R["sensor_msgs/msg/Imu"](
                    header=header(t, "imu_link"), orientation=R["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=np.zeros(9), angular_velocity=vec(), angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=vec(z=9.81), linear_acceleration_covariance=np.zeros(9))
                w.write(conns[(rid, "imu")], int((t + log_delay) * 1e9), ts.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
            if k % 5 == 0:
                # Each frame differs, as a live camera's do (the scene gate refuses frozen frames).
                jpeg = np.frombuffer(grey_jpeg(640, 480, variant=k + 1), dtype=np.uint8)
                img = R["sensor_msgs/msg/CompressedImage"](header=header(t, "camera_front"), format="jpeg", data=jpeg)
                w.write(conns[("go2", "camera")], int((t + log_delay) * 1e9),
                        ts.serialize_cdr(img, "sensor_msgs/msg/CompressedImage"))
    return path


SIM_TOPIC_MAP = TOPIC_MAP.replace("odom_to_world: [0.0, 1.0, 0.0]", "odom_to_world: [0.0, 0.0, 0.0]").replace(
    "odom_to_world: [0.0, -1.2, 0.0]", "odom_to_world: [0.0, 0.0, 0.0]")


def write_sim_bag(path: Path, scenario: str = "S3", *, seconds: float = 6.0, t0: float = 1_765_800_000.0) -> Path:
    """A recording of the simulated lab with both robots standing: the simulator's noisy
    odometry and IMU at 50 Hz and the Go2's rendered JPEG frames (10 Hz), as a ROS 2 driver
    would have written them (odom frame = world frame here)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from shared.sim import World, load_scenario, make_robots

    ts = get_typestore(Stores.ROS2_HUMBLE)
    R = ts.types
    world = World(load_scenario(scenario))
    robots = make_robots(world)

    def header(t: float, frame: str) -> Any:
        sec, nsec = ros_time(t)
        return R["std_msgs/msg/Header"](stamp=R["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)

    def vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return R["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {(rid, s): w.add_connection(f"/{rid}/{s}", t, typestore=ts) for rid in robots
                 for s, t in (("odom", "nav_msgs/msg/Odometry"), ("imu", "sensor_msgs/msg/Imu"))}
        cam = w.add_connection("/go2/camera/compressed", "sensor_msgs/msg/CompressedImage", typestore=ts)
        for k in range(int(seconds * 50)):
            world.step_to(k / 50.0)
            t = t0 + world.now
            log_ns = int((t + 0.004) * 1e9)
            for rid, robot in robots.items():
                robot.apply_velocity(0.0, 0.0)
                o = robot.read_odometry()
                qx, qy, qz, qw = quaternion_from_yaw(o.theta)
                odom = R["nav_msgs/msg/Odometry"](
                    header=header(t, "odom"), child_frame_id="base_link",
                    pose=R["geometry_msgs/msg/PoseWithCovariance"](
                        pose=R["geometry_msgs/msg/Pose"](
                            position=R["geometry_msgs/msg/Point"](x=o.x, y=o.y, z=0.0),
                            orientation=R["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)),
                        covariance=np.array(pose_covariance(o.sigma_xy, o.sigma_theta))),
                    twist=R["geometry_msgs/msg/TwistWithCovariance"](
                        twist=R["geometry_msgs/msg/Twist"](linear=vec(o.v), angular=vec(z=o.omega)),
                        covariance=np.zeros(36)))
                w.write(conns[(rid, "odom")], log_ns, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
                i = robot.read_imu()
                imu = R["sensor_msgs/msg/Imu"](
                    header=header(t, "imu_link"), orientation=R["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=np.zeros(9), angular_velocity=vec(z=i.yaw_rate),
                    angular_velocity_covariance=np.zeros(9), linear_acceleration=vec(i.accel_x, i.accel_y, 9.81),
                    linear_acceleration_covariance=np.zeros(9))
                w.write(conns[(rid, "imu")], log_ns, ts.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
            img = robots["go2"].capture_frame()
            if img is not None:
                msg = R["sensor_msgs/msg/CompressedImage"](header=header(t, "camera_front"), format="jpeg",
                                                         data=np.frombuffer(img.jpeg, dtype=np.uint8))
                w.write(cam, log_ns, ts.serialize_cdr(msg, "sensor_msgs/msg/CompressedImage"))
    return path
