"""Every MQTT topic name of reachgate, in one place.

Robot topics are per robot so that broker ACLs can give each robot write access to its
own telemetry and read access to its own commands only (mosquitto/acl).
"""

from __future__ import annotations

PREFIX = "reachgate"


def odom(robot_id: str) -> str:
    return f"{PREFIX}/robots/{robot_id}/odom"


def imu(robot_id: str) -> str:
    return f"{PREFIX}/robots/{robot_id}/imu"


def state(robot_id: str) -> str:
    return f"{PREFIX}/robots/{robot_id}/state"


def camera(robot_id: str) -> str:
    return f"{PREFIX}/robots/{robot_id}/camera"


def command(robot_id: str) -> str:
    return f"{PREFIX}/robots/{robot_id}/cmd"


def agent_status(robot_id: str) -> str:
    return f"{PREFIX}/robots/{robot_id}/status"


ALL_ODOM = f"{PREFIX}/robots/+/odom"
ALL_IMU = f"{PREFIX}/robots/+/imu"
ALL_STATE = f"{PREFIX}/robots/+/state"
ALL_CAMERA = f"{PREFIX}/robots/+/camera"
ALL_COMMANDS = f"{PREFIX}/robots/+/cmd"
ALL_AGENT_STATUS = f"{PREFIX}/robots/+/status"

SYNCED = f"{PREFIX}/pipeline/synced"
SYNCED_FRAME = f"{PREFIX}/pipeline/frame"
SCENE = f"{PREFIX}/pipeline/scene"
GEOMETRY = f"{PREFIX}/pipeline/geometry"
PROPOSAL = f"{PREFIX}/pipeline/proposal"


def decision(robot_id: str) -> str:
    return f"{PREFIX}/pipeline/decision/{robot_id}"


ALL_DECISIONS = f"{PREFIX}/pipeline/decision/+"


def events(stage: str) -> str:
    return f"{PREFIX}/events/{stage}"


ALL_EVENTS = f"{PREFIX}/events/+"


def stage_of(topic: str) -> str | None:
    """The stage in a `reachgate/events/<stage>` topic, or None for any other topic."""
    parts = topic.split("/")
    return parts[2] if len(parts) == 3 and parts[0] == PREFIX and parts[1] == "events" else None


def health(service: str, instance: str) -> str:
    """Retained heartbeat of one instance of a service: two scene workers each keep their
    own, so a dead worker's Last Will ("offline") never overwrites a live one's."""
    return f"{PREFIX}/health/{service}/{instance}"


ALL_HEALTH = f"{PREFIX}/health/#"


def robot_of(topic: str) -> str:
    """The robot id in a `reachgate/robots/<id>/...` topic."""
    parts = topic.split("/")
    if len(parts) < 4 or parts[0] != PREFIX or parts[1] != "robots":
        raise ValueError(f"not a robot topic: {topic!r}")
    return parts[2]


def kind_of(topic: str) -> str:
    """Topic with robot ids left out, for counters: `robots/go2/cmd` → `robots.cmd`."""
    parts = topic.split("/")[1:]
    if len(parts) >= 3 and parts[0] == "robots":
        return f"robots.{parts[2]}"
    if len(parts) >= 3 and parts[1] == "decision":
        return "pipeline.decision"
    if len(parts) >= 3 and parts[0] == "health":
        return f"health.{parts[1]}"
    return ".".join(parts)


def shared(group: str, topic_filter: str) -> str:
    """MQTT v5 shared subscription, for scaling model workers out: the broker hands each
    message to one subscriber of the group (scene workers subscribe to SYNCED_FRAME so)."""
    if not group or any(c in group for c in "/+#"):
        raise ValueError(f"share group: expected a name without '/', '+' or '#', got {group!r}")
    return f"$share/{group}/{topic_filter}"


def share_group(topic_filter: str) -> str | None:
    """The group of a `$share/<group>/<filter>` subscription, or None."""
    if not topic_filter.startswith("$share/"):
        return None
    return topic_filter.split("/", 2)[1]


def matches(topic_filter: str, topic: str) -> bool:
    """MQTT topic-filter matching (`+` one level, `#` the rest; `$share/g/` stripped)."""
    if topic_filter.startswith("$share/"):
        topic_filter = topic_filter.split("/", 2)[2]
    f_parts = topic_filter.split("/")
    t_parts = topic.split("/")
    for i, fp in enumerate(f_parts):
        if fp == "#":
            return True
        if i >= len(t_parts):
            return False
        if fp != "+" and fp != t_parts[i]:
            return False
    return len(f_parts) == len(t_parts)
