"""A fake ROS 2 robot process over real Cyclone DDS: `python -m tests.fakes.ros2_robot SPEC.json`.

Plays one or more robots the way a ROS 2 driver does: nav_msgs/Odometry in the `odom`
frame (pose integrated from the cmd_vel it receives, exact unicycle), sensor_msgs/Imu
and, for a camera robot, sensor_msgs/CompressedImage (a grey JPEG), all stamped with
ROS time (the system clock, as a chrony-synchronised robot would), with the ROS 2
sensor-data QoS; it subscribes to cmd_vel (Twist or TwistStamped, reliable).

Every received cmd_vel is appended to `out` as a JSON line `{"t", "gap", "sent", "robot",
"v", "omega"}` (t: system clock when this process took it, which arrived within `gap`
before; sent: a TwistStamped's header stamp, else null), so a test sees what the robot saw. A file
`<control>/<robot>.odom_off` silences that robot's odometry while it exists (a crashed
localisation node). SPEC: {"domain_id", "out", "control", "robots": {id: {"odom",
"imu", "camera"|null, "cmd_vel", "cmd_type", "odom_rate", "imu_rate", "camera_rate",
"sigma_xy", "sigma_theta"}}}. Stops on SIGTERM.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from services.agent.ros2 import messages as M
from services.agent.ros2.convert import pose_covariance, quaternion_from_yaw, ros_time
from services.agent.ros2.dds import COMMAND_QOS, SENSOR_QOS
from services.agent.ros2.settings import dds_topic
from tests.fakes.robots import grey_jpeg


class FakeRos2Robot:
    def __init__(self, dp: DomainParticipant, rid: str, spec: dict[str, Any], out: Any, control: Path) -> None:
        self.rid = rid
        self.spec = spec
        self.out = out
        self.control = control
        self.x = self.y = self.theta = 0.0
        self.v = self.omega = 0.0
        self.t = time.time()
        self.odom_w = DataWriter(dp, Topic(dp, dds_topic(spec["odom"]), M.Odometry), qos=SENSOR_QOS)
        self.imu_w = DataWriter(dp, Topic(dp, dds_topic(spec["imu"]), M.Imu), qos=SENSOR_QOS)
        self.cam_w = (DataWriter(dp, Topic(dp, dds_topic(spec["camera"]), M.CompressedImage), qos=SENSOR_QOS)
                      if spec.get("camera") else None)
        cmd_type = M.TwistStamped if spec.get("cmd_type") == "TwistStamped" else M.Twist
        self.cmd_r = DataReader(dp, Topic(dp, dds_topic(spec["cmd_vel"]), cmd_type), qos=COMMAND_QOS)
        self.frames = 0
        self.last_step = time.time()
        self.next = {"odom": 0.0, "imu": 0.0, "camera": 0.0}

    def step(self, now: float) -> None:
        # A cmd_vel taken now arrived after the previous step: `gap` says how long this
        # process was away (a stall on a loaded machine delays every receipt by that).
        gap, self.last_step = now - self.last_step, now
        for msg in self.cmd_r.take(N=64):
            twist = msg.twist if isinstance(msg, M.TwistStamped) else msg
            if not isinstance(twist, M.Twist):
                continue
            self._advance(now)
            self.v, self.omega = twist.linear.x, twist.angular.z
            # "t" is when this loop took it (late after a stall of this process);
            # "sent" the sender's stamp, for a TwistStamped (what the agent decided when).
            sent = (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                    if isinstance(msg, M.TwistStamped) else None)
            self.out.write(json.dumps({"t": now, "gap": gap, "sent": sent, "robot": self.rid,
                                       "v": self.v, "omega": self.omega}) + "\n")
            self.out.flush()
        self._advance(now)
        stamp = M.Time(*ros_time(now))
        if now >= self.next["odom"]:
            self.next["odom"] = now + 1.0 / self.spec["odom_rate"]
            if not (self.control / f"{self.rid}.odom_off").exists():
                qx, qy, qz, qw = quaternion_from_yaw(self.theta)
                self.odom_w.write(M.Odometry(
                    header=M.Header(stamp=stamp, frame_id="odom"), child_frame_id="base_link",
                    pose=M.PoseWithCovariance(
                        pose=M.Pose(position=M.Point(x=self.x, y=self.y),
                                    orientation=M.Quaternion(x=qx, y=qy, z=qz, w=qw)),
                        covariance=pose_covariance(self.spec["sigma_xy"], self.spec["sigma_theta"])),
                    twist=M.TwistWithCovariance(twist=M.Twist(linear=M.Vector3(x=self.v),
                                                              angular=M.Vector3(z=self.omega)))))
        if now >= self.next["imu"]:
            self.next["imu"] = now + 1.0 / self.spec["imu_rate"]
            self.imu_w.write(M.Imu(header=M.Header(stamp=stamp, frame_id="imu_link"),
                                   angular_velocity=M.Vector3(z=self.omega),
                                   linear_acceleration=M.Vector3(z=9.81)))
        if self.cam_w is not None and now >= self.next["camera"]:
            self.next["camera"] = now + 1.0 / self.spec["camera_rate"]
            # Each frame differs, as a live camera's do (the scene gate refuses frozen frames).
            self.frames += 1
            self.cam_w.write(M.CompressedImage(header=M.Header(stamp=stamp, frame_id="camera_front"),
                                               format="jpeg", data=list(grey_jpeg(640, 480, variant=self.frames))))

    def _advance(self, now: float) -> None:
        dt = max(0.0, now - self.t)
        self.t = now
        if self.omega != 0.0:
            th1 = self.theta + self.omega * dt
            r = self.v / self.omega
            self.x += r * (math.sin(th1) - math.sin(self.theta))
            self.y -= r * (math.cos(th1) - math.cos(self.theta))
            self.theta = th1
        else:
            self.x += self.v * math.cos(self.theta) * dt
            self.y += self.v * math.sin(self.theta) * dt


def main(argv: list[str]) -> int:
    spec = json.loads(Path(argv[0]).read_text())
    running = True

    def stop(signum: int, frame: object) -> None:
        nonlocal running
        running = False

    signal.signal(signal.SIGTERM, stop)
    dp = DomainParticipant(int(spec["domain_id"]))
    control = Path(spec["control"])
    with open(spec["out"], "a") as out:
        robots = [FakeRos2Robot(dp, rid, r, out, control) for rid, r in spec["robots"].items()]
        print("fake ros2 robot ready", flush=True)
        while running:
            now = time.time()
            for r in robots:
                r.step(now)
            time.sleep(0.005)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
