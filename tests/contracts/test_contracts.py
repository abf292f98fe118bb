"""Contracts: committed schemas, strict validation, authority rules, frame encoding."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

import contracts
from contracts import (
    CameraFrameHeader,
    CommandPacket,
    Decision,
    DecisionLabel,
    FrameDecodeError,
    Odometry,
    Sigma,
    Verdict,
    decode_frame,
    encode_frame,
)
from contracts import topics as T
from contracts.export import drifted, render_schemas


def test_committed_json_schemas_match_the_models():
    assert drifted() == [], "run `reachgate schemas --write` and commit contracts/schemas/"
    assert len(render_schemas()) == len(contracts.MESSAGES)


def test_public_names_are_sorted_and_exported():
    assert contracts.__all__ == sorted(contracts.__all__)
    for name in contracts.__all__:
        assert hasattr(contracts, name), name


def test_unknown_fields_are_refused_not_ignored():
    with pytest.raises(ValidationError, match="extra"):
        Odometry(robot_id="go2", seq=0, stamp=1.0, x=0, y=0, theta=0, v=0, omega=0, speeed=1.0)


def test_non_finite_pose_is_refused():
    with pytest.raises(ValidationError, match="finite"):
        Odometry(robot_id="go2", seq=0, stamp=1.0, x=float("nan"), y=0, theta=0, v=0, omega=0)


def test_only_a_safe_decision_may_carry_motion():
    base = dict(cycle_id=1, robot_id="go2", stamp=1.0, sensor_stamp=0.9, reason="x")
    with pytest.raises(ValidationError, match="zero velocity"):
        Decision(**base, label=DecisionLabel.WAIT, sigma=Sigma.UNSAFE, verdict=Verdict.REPLAN,
                 u_safe={"v": 0.2, "omega": 0.0})
    with pytest.raises(ValidationError, match="verdict SAFE"):
        Decision(**base, label=DecisionLabel.PROCEED, sigma=Sigma.SAFE, verdict=Verdict.STOP)
    with pytest.raises(ValidationError, match="zero velocity"):
        CommandPacket(robot_id="go2", seq=1, cycle_id=1, t_k=1.0, T_valid=1.5, u_safe={"v": 0.2, "omega": 0},
                      d=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, reason="x")


def test_camera_frames_travel_as_jpeg_bytes_after_a_small_header():
    header = CameraFrameHeader(robot_id="go2", seq=3, stamp=2.5, width=640, height=480)
    jpeg = b"\xff\xd8" + bytes(range(256)) * 10
    payload = encode_frame(header, jpeg)
    assert payload.endswith(jpeg)  # raw bytes, no base64
    assert len(payload) - len(jpeg) < 300
    assert decode_frame(payload) == (header, jpeg)
    with pytest.raises(FrameDecodeError, match="magic"):
        decode_frame(b"XXXX" + payload[4:])
    with pytest.raises(FrameDecodeError, match="JPEG"):
        decode_frame(payload[: len(payload) - len(jpeg)] + b"not a jpeg")


def test_topic_filters_follow_mqtt_wildcards():
    assert T.matches(T.ALL_ODOM, T.odom("go2"))
    assert not T.matches(T.ALL_ODOM, T.imu("go2"))
    assert T.matches("reachgate/#", T.command("svea"))
    assert T.matches(T.shared("vlm", T.SYNCED_FRAME), T.SYNCED_FRAME)
    assert T.robot_of(T.command("svea")) == "svea"
    assert T.kind_of(T.decision("go2")) == "pipeline.decision"
