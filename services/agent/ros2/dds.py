"""`Ros2Robot`: the agent's `RobotInterface` over Cyclone DDS with ROS 2 conventions.

Subscribes to the robot's nav_msgs/Odometry, sensor_msgs/Imu and (camera robot)
sensor_msgs/CompressedImage on `rt/<topic>` with the ROS 2 sensor-data QoS (best effort,
volatile, keep last 5) and publishes cmd_vel (geometry_msgs Twist or TwistStamped) with
the ROS 2 default QoS (reliable, volatile, keep last 10), in the configured DDS domain.

Reads drain the DDS reader and return the newest *new* measurement converted to the
agent's clock and world frame (`convert`), or None: the agent never republishes an old
pose as fresh. A message that does not convert (wrong frame, clock skew, bad covariance)
is refused, counted by reason and logged once per reason.

The one decision made here: a robot whose odometry (or IMU, or camera) has been silent
for `stream_timeout_s` — or never arrived — is kept stopped. The adapter reports it by
name (`no odometry on rt/svea/odom after 2.0 s`) and sends zero velocity whatever the
agent asks, until the stream is back. Freshness of commands, the watchdog and the stop
manoeuvre stay in the agent. This module never publishes a non-zero velocity that did
not come from the agent.

DDS transport settings (interfaces, peers, multicast) come from Cyclone's own
`CYCLONEDDS_URI`; see docs/integrators.md for a loopback-only example.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from services.agent.ros2 import messages as M
from services.agent.ros2.convert import (
    BadMessage,
    Conversion,
    camera_image,
    imu_reading,
    odometry_reading,
    twist_command,
)
from services.agent.ros2.settings import Ros2Map, dds_topic
from shared.clock import Clock
from shared.limits import at_most
from shared.logs import get_logger

#: rclcpp's SensorDataQoS: best effort, volatile, keep last 5.
SENSOR_QOS = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(5))
#: rclcpp's default QoS: reliable, volatile, keep last 10.
COMMAND_QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
                  Policy.History.KeepLast(10))

#: Words for the log line a silent stream gets.
_WHAT = {"odom": "odometry", "imu": "IMU", "camera": "camera images"}


class _Stream:
    """One subscribed topic: the newest unread converted value and when the last one came."""

    def __init__(self, name: str, reader: DataReader[Any], topic: str, convert: Any) -> None:
        self.name = name
        self.reader = reader
        self.topic = topic
        self.convert = convert
        self.latest: Any = None
        self.last_receipt: float | None = None
        self.silent_reported = False


class Ros2Robot:
    """A ROS 2 robot seen through DDS. `platform` comes from the team file."""

    def __init__(self, robot_id: str, ros: Ros2Map, conv: Conversion, clock: Clock, *, platform: str,
                 participant: DomainParticipant | None = None) -> None:
        self.robot_id = robot_id
        self.ros = ros
        self.conv = conv
        self.clock = clock
        self.platform = platform
        self.counters: Counter[str] = Counter()
        self.participant = participant or DomainParticipant(ros.domain_id)
        self.started = clock.now()
        self._refused_logged: set[str] = set()
        self.log = get_logger("reachgate.agent.ros2", service="agent", robot_id=robot_id)
        types: dict[str, tuple[Any, Any]] = {"odom": (M.Odometry, odometry_reading), "imu": (M.Imu, imu_reading),
                 "camera": (M.CompressedImage, camera_image)}
        self.streams: dict[str, _Stream] = {}
        for name, stream in ros.streams().items():
            kind, fn = types[name]
            name_on_dds = dds_topic(stream.topic)
            topic: Topic[Any] = Topic(self.participant, name_on_dds, kind)
            self.streams[name] = _Stream(name, DataReader(self.participant, topic, qos=SENSOR_QOS), name_on_dds, fn)
        self.cmd_topic = dds_topic(ros.cmd_vel.topic)
        cmd_type = M.TwistStamped if ros.cmd_vel.type == "TwistStamped" else M.Twist
        self._cmd_writer = DataWriter(self.participant, Topic(self.participant, self.cmd_topic, cmd_type),
                                      qos=COMMAND_QOS)
        self.last_sent: tuple[float, float] | None = None
        #: Silent-stream reports as logged (`no odometry on rt/svea/odom after 2.0 s`), oldest first.
        self.reports: list[str] = []

    # -- RobotInterface -------------------------------------------------------------

    def read_odometry(self) -> OdometryReading | None:
        return self._take("odom")

    def read_imu(self) -> ImuReading | None:
        return self._take("imu")

    def capture_frame(self) -> CameraImage | None:
        if "camera" not in self.streams:
            return None
        return self._take("camera")

    def apply_velocity(self, v: float, omega: float) -> None:
        silent = self.silent_streams()
        if silent and (v, omega) != (0.0, 0.0):
            # Held: the gates verified this command from measurements this robot no longer
            # delivers; a robot that cannot be seen must not move.
            self.counters[f"held.no_{silent[0]}"] += 1
            v, omega = 0.0, 0.0
        self._send(v, omega)

    def _send(self, v: float, omega: float) -> None:
        cmd = twist_command(v, omega, self.clock.now(), self.conv)
        twist = M.Twist(linear=M.Vector3(x=cmd.linear_x), angular=M.Vector3(z=cmd.angular_z))
        msg: Any = twist
        if self.ros.cmd_vel.type == "TwistStamped":
            msg = M.TwistStamped(header=M.header(cmd.stamp, cmd.frame_id), twist=twist)
        self._cmd_writer.write(msg)
        self.counters["published.cmd_vel"] += 1
        self.last_sent = (v, omega)

    # -- health ---------------------------------------------------------------------

    def silent_streams(self) -> list[str]:
        """Streams never heard or silent for longer than `stream_timeout_s`, odometry first;
        a timed-out stream is reported (log line, counter, `report`) once per silence."""
        now = self.clock.now()
        out = []
        for name, s in self.streams.items():
            self._drain(s, now)
            since = s.last_receipt if s.last_receipt is not None else self.started
            timed_out = not at_most(now - since, self.ros.stream_timeout_s)
            if timed_out and not s.silent_reported:
                s.silent_reported = True
                self.counters[f"silent.{name}"] += 1
                report = f"no {_WHAT[name]} on {s.topic} after {self.ros.stream_timeout_s:.1f} s"
                self.reports.append(report)
                self.log.warning("stream_silent", stream=name, topic=s.topic, action="kept_stopped", message=report)
            if timed_out or s.last_receipt is None:  # never heard: nothing to move on yet
                out.append(name)
            elif s.silent_reported:
                s.silent_reported = False
                self.log.info("stream_back", stream=name, topic=s.topic)
        return out

    def close(self) -> None:
        # Stop the robot before letting go of DDS: the robot's own cmd_vel timeout is the
        # last line, not the first.
        self._send(0.0, 0.0)

    # -- internals ------------------------------------------------------------------

    def _take(self, name: str) -> Any:
        s = self.streams[name]
        self._drain(s, self.clock.now())
        value, s.latest = s.latest, None
        return value

    def _drain(self, s: _Stream, now: float) -> None:
        for sample in s.reader.take(N=64):
            if not isinstance(sample, M.Odometry | M.Imu | M.CompressedImage):
                continue  # an invalid-data sample (dispose, no writers): not a measurement
            try:
                s.latest = s.convert(sample, self.conv, now)
            except BadMessage as exc:
                self.counters[f"rejected.{exc.reason}"] += 1
                key = f"{s.name}:{exc.reason}"
                if key not in self._refused_logged:
                    self._refused_logged.add(key)
                    self.log.warning("message_refused", stream=s.name, topic=s.topic, reason=exc.reason,
                                     detail=exc.detail)
                continue
            s.last_receipt = now
