"""Hostile inputs for every topic a gate subscribes to, generated from the contracts.

Each subscribed topic has the contract it expects (`INPUTS`) and a valid seed message.
A hostile message is the seed with one or more fields replaced by what a broken robot,
a lying model or an attacker sends (NaN/±Inf, numbers as text, wrong types, huge and
odd unicode strings, missing required keys, unknown keys), truncated JSON, random bytes,
or, for camera frames, a corrupt, black, oversized or mis-sized JPEG. Every message is
labelled with what it must produce:

    invalid          the contract refuses it: counted as `rejected.invalid_payload` by
                     every service subscribed to the topic
    refused_valid    a valid contract that a stamp window or an origin check must refuse
                     (a stamp 10^6 s ahead, a frame from a robot without a camera, a
                     black frame): counted under its own reason

The mutations take a `Chooser` (`random.Random`, or `HypothesisChooser` over `st.data()`),
so one generator serves the seeded stack fuzz and the hypothesis property tests.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import cv2
import numpy as np

from contracts import (
    CameraFrameHeader,
    CommandPacket,
    Contract,
    Decision,
    FailureEvent,
    FrameRef,
    GeometricScene,
    Imu,
    Odometry,
    Polygon,
    Pose,
    Proposal,
    RobotState,
    SceneInterpretation,
    SyncedPacket,
    SyncedRobotState,
    VlmScene,
    encode_frame,
)
from contracts import topics as T

X = TypeVar("X")


class Chooser(Protocol):
    def choice(self, seq: Sequence[X]) -> X: ...

    def randint(self, a: int, b: int) -> int: ...

    def randbytes(self, n: int) -> bytes: ...


class HypothesisChooser:
    """A `Chooser` that draws from hypothesis (so failures shrink and replay)."""

    def __init__(self, data: Any) -> None:
        from hypothesis import strategies as st

        self._data, self._st = data, st

    def choice(self, seq: Sequence[X]) -> X:
        return self._data.draw(self._st.sampled_from(list(seq)))

    def randint(self, a: int, b: int) -> int:
        return int(self._data.draw(self._st.integers(a, b)))

    def randbytes(self, n: int) -> bytes:
        return bytes(self._data.draw(self._st.binary(min_size=n, max_size=n)))


@dataclass(frozen=True)
class Hostile:
    topic: str
    payload: bytes
    kind: str  # "invalid" | "refused_valid"
    #: For refused_valid: the counter reason it must produce somewhere.
    reason: str = ""
    what: str = ""


# --- valid seeds, one per input contract ------------------------------------------------

W, H = 640, 480


def _jpeg(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 70])
    assert ok
    return buf.tobytes()


_NOISE = np.random.default_rng(5).integers(60, 200, size=(H, W, 3), dtype=np.uint8)
LIVE_JPEG = _jpeg(_NOISE)
BLACK_JPEG = _jpeg(np.zeros((H, W, 3), np.uint8))
SMALL_JPEG = _jpeg(_NOISE[:120, :160])


def _sof_patched(jpeg: bytes, w: int, h: int) -> bytes:
    """The same JPEG with its frame header claiming w x h (an 'oversized' frame)."""
    i = jpeg.index(b"\xff\xc0")
    return jpeg[:i + 5] + h.to_bytes(2, "big") + w.to_bytes(2, "big") + jpeg[i + 9:]


def seeds(now: float) -> dict[str, Contract]:
    """A valid message per input topic, stamped `now` (robots: go2 with camera, svea)."""
    pose = Pose(x=0.0, y=1.0, theta=0.0, sigma_xy=0.02, sigma_theta=0.01)
    frame = FrameRef(robot_id="go2", camera_id="front", seq=3, stamp=now, width=W, height=H, camera_pose=pose)
    state = SyncedRobotState(robot_id="go2", pose=pose, v=0.0, omega=0.0, yaw_rate=0.0, mode="active", streams=[])
    packet = SyncedPacket(cycle_id=5, stamp=now, robots={"go2": state}, frame=frame, skew=0.0)
    square = Polygon(exterior=[(2.0, 0.5), (2.5, 0.5), (2.5, 1.0), (2.0, 1.0)])
    return {
        "odom": Odometry(robot_id="go2", seq=1, stamp=now, x=0.0, y=1.0, theta=0.0, v=0.0, omega=0.0),
        "imu": Imu(robot_id="go2", seq=1, stamp=now, yaw_rate=0.0),
        "state": RobotState(robot_id="go2", seq=1, stamp=now, platform="go2"),
        "camera": CameraFrameHeader(robot_id="go2", seq=1, stamp=now, width=W, height=H),
        "frame": packet,
        "synced": packet.model_copy(update={"frame": None}),
        "scene": SceneInterpretation(cycle_id=5, frame=frame, backend="fuzz",
                                     scene=VlmScene(objects=[], floor=[], hazards=[])),
        "geometry": GeometricScene(cycle_id=5, observed_at=now, expires_at=now + 1.5, frame=frame, obstacles=[],
                                   hazards=[square], free_space=None, robots={}),
        "proposal": Proposal(cycle_id=5, stamp=now, action="PROCEED", backend="fuzz"),
        "decision": Decision(cycle_id=5, robot_id="go2", stamp=now, label="WAIT", sigma="UNSAFE", verdict=None,
                             reason="fuzz", sensor_stamp=now),
        "events": FailureEvent(stage="sync", reason="fuzz", stamp=now, frame_stamp=now),
        "cmd": CommandPacket(robot_id="go2", seq=1, cycle_id=5, t_k=now, T_valid=1.5, u_safe={"v": 0.0, "omega": 0.0},
                             d="HOLD", sigma="UNSAFE", reason="fuzz"),
    }


#: topic kind → (concrete topic, contract, how payloads are framed)
def topics() -> dict[str, tuple[str, type[Contract], str]]:
    return {
        "odom": (T.odom("go2"), Odometry, "json"),
        "imu": (T.imu("go2"), Imu, "json"),
        "state": (T.state("go2"), RobotState, "json"),
        "camera": (T.camera("go2"), CameraFrameHeader, "frame"),
        "frame": (T.SYNCED_FRAME, SyncedPacket, "frame"),
        "synced": (T.SYNCED, SyncedPacket, "json"),
        "scene": (T.SCENE, SceneInterpretation, "json"),
        "geometry": (T.GEOMETRY, GeometricScene, "json"),
        "proposal": (T.PROPOSAL, Proposal, "json"),
        "decision": (T.decision("go2"), Decision, "json"),
        "events": (T.events("geometry"), FailureEvent, "json"),
        "cmd": (T.command("go2"), CommandPacket, "json"),
    }


# --- mutations ----------------------------------------------------------------------------

# Rendered as the bare JSON tokens NaN / Infinity / -Infinity by `_dumps`.
_NAN, _INF, _NINF = "__NaN__", "__Inf__", "__NInf__"
HOSTILE_VALUES: tuple[Any, ...] = (
    _NAN, _INF, _NINF, "1.5", "NaN", "", "x" * 70_000, "\u202e\u0000\ud7ff\U0001f916 ünï", None, True, False,
    [], {}, -1, 2**70, 0.5, -1e308, [1.0, _NAN], {"nested": _NAN},
)


def _hostile(r: Chooser) -> Any:
    return copy.deepcopy(r.choice(HOSTILE_VALUES))  # never share a mutable value between documents


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _set(node: Any, path: tuple[Any, ...], value: Any) -> None:
    for p in path[:-1]:
        node = node[p]
    if isinstance(node, dict | list):
        node[path[-1]] = value


def _delete(node: Any, path: tuple[Any, ...]) -> None:
    for p in path[:-1]:
        node = node[p]
    if isinstance(node, dict):
        node.pop(path[-1], None)
    else:
        del node[path[-1]]


def _dumps(doc: Any) -> bytes:
    text = json.dumps(doc, allow_nan=True)
    return text.replace('"__NaN__"', "NaN").replace('"__Inf__"', "Infinity").replace('"__NInf__"', "-Infinity").encode()


def mutate_json(seed: dict[str, Any], r: Chooser) -> bytes:
    """One hostile rendering of a valid seed document."""
    doc = json.loads(json.dumps(seed))
    how = r.choice(("replace", "replace", "replace", "delete", "extra", "truncate", "wrap", "bytes", "empty"))
    paths = _paths(doc)
    if how == "replace" and paths:
        for _ in range(r.randint(1, 3)):
            paths = _paths(doc) or [("unexpected",)]
            _set(doc, r.choice(paths), _hostile(r))
        return _dumps(doc)
    if how == "delete" and paths:
        _delete(doc, r.choice([p for p in paths if len(p) == 1] or paths))
        return _dumps(doc)
    if how == "extra":
        doc["unexpected_field_" + str(r.randint(0, 99))] = _hostile(r)
        return _dumps(doc)
    text = _dumps(doc)
    if how == "truncate":
        return text[: r.randint(0, max(0, len(text) - 1))]
    if how == "wrap":
        return b"[" + text + b"]"
    if how == "bytes":
        return r.randbytes(r.randint(1, 256))
    return b""


def parses(model: type[Contract], payload: bytes, framing: str) -> bool:
    from contracts import decode_frame

    try:
        if framing == "frame":
            decode_frame(payload, model)
        else:
            model.from_bytes(payload)
    except Exception:
        return False
    return True


def hostile_message(kind: str, now: float, r: Chooser) -> Hostile:
    """An invalid message for topic `kind` (see `topics()`), never one its contract accepts."""
    topic, model, framing = topics()[kind]
    seed = seeds(now)[kind]
    for _ in range(20):
        if framing == "frame":
            part = r.choice(("header", "header", "jpeg_junk", "magic", "length"))
            head = seed.to_bytes()
            if part == "header":
                payload = b"RGF1" + _len(mutate_json(json.loads(head), r)) + LIVE_JPEG
            elif part == "jpeg_junk":
                payload = encode_frame(seed, b"\x00" + r.randbytes(r.randint(0, 64)))
            elif part == "magic":
                payload = r.randbytes(4) + encode_frame(seed, LIVE_JPEG)[4:]
            else:
                payload = b"RGF1" + r.randint(5000, 2**32 - 1).to_bytes(4, "big") + head + LIVE_JPEG
        else:
            payload = mutate_json(json.loads(seed.to_bytes()), r)
        if not parses(model, payload, framing):
            return Hostile(topic, payload, "invalid", what=f"{kind}")
    return Hostile(topic, b"\x00garbage", "invalid", what=f"{kind}:fallback")


def _len(head: bytes) -> bytes:
    return len(head).to_bytes(4, "big") + head


def refused_valid_messages(now: float) -> list[Hostile]:
    """Valid contracts that a window or an origin check must refuse, with the reason."""
    s = seeds(now)
    ahead = now + 1e6
    out = [
        Hostile(T.odom("go2"), s["odom"].model_copy(update={"stamp": ahead, "seq": 77}).to_bytes(), "refused_valid",
                "future_stamp", "odom 10^6 s ahead"),
        Hostile(T.imu("svea"), Imu(robot_id="svea", seq=9, stamp=ahead, yaw_rate=0.0).to_bytes(), "refused_valid",
                "future_stamp", "imu 10^6 s ahead"),
        Hostile(T.camera("svea"), encode_frame(CameraFrameHeader(robot_id="svea", seq=1, stamp=now, width=W, height=H),
                                               LIVE_JPEG), "refused_valid", "not_a_camera_robot", "frame from the SVEA"),
        Hostile(T.odom("ghost"), s["odom"].model_copy(update={"robot_id": "ghost"}).to_bytes(), "refused_valid",
                "unknown_robot", "odom from an unconfigured robot"),
        Hostile(T.GEOMETRY, s["geometry"].model_copy(update={"observed_at": ahead, "expires_at": ahead + 1}).to_bytes(),
                "refused_valid", "future_scene", "geometric scene 10^6 s ahead"),
        Hostile(T.events("scene"), s["events"].model_copy(update={"stage": "scene", "frame_stamp": ahead}).to_bytes(),
                "refused_valid", "future_event", "scene failure 10^6 s ahead"),
    ]
    frame: SyncedPacket = s["frame"]  # type: ignore[assignment]
    assert frame.frame is not None
    for k, (jpeg, reason) in enumerate(((BLACK_JPEG, "black_frame"), (LIVE_JPEG[:400], "undecodable_frame"),
                                        (_sof_patched(SMALL_JPEG, 8000, 8000), "oversized_frame"),
                                        (SMALL_JPEG, "inconsistent_frame"))):
        # A distinct frame each (the scene gate drops a repeat delivery of one frame).
        f = frame.model_copy(update={"frame": frame.frame.model_copy(update={"seq": 100 + k})})
        out.append(Hostile(T.SYNCED_FRAME, encode_frame(f, jpeg), "refused_valid", reason, f"synced frame: {reason}"))
    assert frame.frame is not None
    fut = frame.model_copy(update={"frame": frame.frame.model_copy(update={"stamp": ahead})})
    out.append(Hostile(T.SYNCED_FRAME, encode_frame(fut, LIVE_JPEG), "refused_valid", "future_stamp",
                       "synced frame 10^6 s ahead"))
    return out


def garbage(r: Chooser, kind_topics: Sequence[str], *, max_len: int = 4096) -> Hostile:
    """Raw bytes on a topic: never a valid message of any contract."""
    payload = r.randbytes(r.randint(0, max_len))
    if payload.startswith((b"{", b"[", b"RGF1")):
        payload = b"\x00" + payload
    return Hostile(r.choice(list(kind_topics)), payload, "invalid", what="garbage")
