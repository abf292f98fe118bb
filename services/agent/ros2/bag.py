"""Recorded robots: a rosbag2 (MCAP or sqlite3) as one `RobotInterface` per robot.

Reads the bag with `rosbags` (no ROS installation), converts every mapped message with
the same functions the live adapter uses (`convert`), on the bag's recording clock: a
message becomes available at its log time, stamped with its header stamp + clock offset.
`BagRobot` hands each reading out once, when the simulated clock reaches its log time,
and records what the agent applied (the commands that would have gone out on cmd_vel).
A recorded robot does not react to them: a replay checks the gates on recorded input,
open loop. Refused messages are counted by stream and reason, never repaired.
"""

from __future__ import annotations

from bisect import bisect_right
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from services.agent.ros2.convert import (
    BadMessage,
    Conversion,
    camera_image,
    imu_reading,
    odometry_reading,
)
from services.agent.ros2.settings import Ros2Map
from shared.clock import Clock

#: ROS 2 message type each agent stream must be recorded as.
MSGTYPES = {"odom": "nav_msgs/msg/Odometry", "imu": "sensor_msgs/msg/Imu",
            "camera": "sensor_msgs/msg/CompressedImage"}
_CONVERT = {"odom": odometry_reading, "imu": imu_reading, "camera": camera_image}


class BagError(ValueError):
    """A bag that cannot be replayed with this map; the message names the topic."""


@dataclass
class Recording:
    """One robot's converted readings, by stream, in log-time order."""

    times: dict[str, list[float]] = field(default_factory=dict)
    readings: dict[str, list[Any]] = field(default_factory=dict)
    refused: Counter[str] = field(default_factory=Counter)


def read_bag(path: str | Path, maps: dict[str, Ros2Map], conversions: dict[str, Conversion]) -> dict[str, Recording]:
    """Every mapped stream of every robot, converted. BagError when a mapped topic is
    missing from the bag, recorded with another type, or has no usable message."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise BagError(f"BAG: no such file or folder {path}")
    wanted: dict[str, tuple[str, str]] = {}  # ROS topic → (robot, stream)
    for rid, m in maps.items():
        for stream, s in m.streams().items():
            wanted["/" + s.topic.lstrip("/")] = (rid, stream)
    out = {rid: Recording() for rid in maps}
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    try:
        reader_cm = AnyReader([path], default_typestore=typestore)
    except Exception as exc:  # rosbags raises its own tree for unreadable bags
        raise BagError(f"BAG: cannot read {path}: {exc}") from exc
    with reader_cm as reader:
        conns = {}
        for c in reader.connections:
            key = "/" + c.topic.lstrip("/")
            if key in wanted:
                rid, stream = wanted[key]
                if c.msgtype != MSGTYPES[stream]:
                    raise BagError(f"{c.topic}: recorded as {c.msgtype}, the map says {stream} ({MSGTYPES[stream]})")
                conns[c.id] = c
        for topic, (rid, stream) in wanted.items():
            if not any("/" + c.topic.lstrip("/") == topic for c in conns.values()):
                raise BagError(f"{topic}: not in {path} ({stream} of robot {rid}); "
                               f"topics: {', '.join(sorted(c.topic for c in reader.connections))}")
        for conn, t_ns, raw in reader.messages(connections=list(conns.values())):
            rid, stream = wanted["/" + conn.topic.lstrip("/")]
            rec = out[rid]
            t = t_ns * 1e-9
            try:
                reading = _CONVERT[stream](reader.deserialize(raw, conn.msgtype), conversions[rid], t)
            except BadMessage as exc:
                rec.refused[f"{stream}.{exc.reason}"] += 1
                continue
            rec.times.setdefault(stream, []).append(t)
            rec.readings.setdefault(stream, []).append(reading)
    for rid, rec in out.items():
        for stream in maps[rid].streams():
            if not rec.times.get(stream):
                raise BagError(f"{maps[rid].streams()[stream].topic}: no usable {stream} message for robot {rid} "
                               f"(refused: {dict(rec.refused) or 'none'})")
    return out


class BagRobot:
    """`RobotInterface` over one robot's recording, on a (simulated) clock."""

    def __init__(self, recording: Recording, clock: Clock, *, platform: str) -> None:
        self.recording = recording
        self.clock = clock
        self.platform = platform
        self._next = {s: 0 for s in recording.times}
        #: (t, v, omega) the agent applied: the cmd_vel a live run would have sent.
        self.applied: list[tuple[float, float, float]] = []

    def _take(self, stream: str) -> Any:
        times = self.recording.times.get(stream)
        if not times:
            return None
        k = bisect_right(times, self.clock.now())  # readings logged up to now
        if k <= self._next[stream]:
            return None
        self._next[stream] = k
        return self.recording.readings[stream][k - 1]

    def read_odometry(self) -> OdometryReading | None:
        return self._take("odom")

    def read_imu(self) -> ImuReading | None:
        return self._take("imu")

    def capture_frame(self) -> CameraImage | None:
        return self._take("camera")

    def apply_velocity(self, v: float, omega: float) -> None:
        if not self.applied or self.applied[-1][1:] != (v, omega):
            self.applied.append((self.clock.now(), v, omega))

    @property
    def span(self) -> tuple[float, float]:
        ts = [t for times in self.recording.times.values() for t in (times[0], times[-1])]
        return min(ts), max(ts)
