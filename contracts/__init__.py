"""reachgate message contracts: pydantic models, topic names, frame encoding.

The JSON Schemas exported from these models are committed in `contracts/schemas/` for
robots that are not written in Python; `tests/contracts/test_schemas.py` fails when they
drift. Regenerate with `reachgate schemas --write`.
"""

from contracts._base import Contract, FiniteFloat, StrictInt
from contracts.frames import FrameDecodeError, decode_frame, encode_frame
from contracts.pipeline import (
    ZERO_VELOCITY,
    Action,
    CommandPacket,
    Decision,
    DecisionLabel,
    FailureEvent,
    FrameRef,
    GeometricScene,
    GoalCue,
    GoalRegion,
    Health,
    ImageRegion,
    InflationTerms,
    LatencyTrace,
    ObjectLabel,
    Obstacle,
    Polygon,
    Pose,
    Proposal,
    RobotConstraints,
    SceneInterpretation,
    SceneObject,
    Sigma,
    StepSet,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
    VelocityCommand,
    Verdict,
    VlmScene,
    WorldLayers,
)
from contracts.telemetry import AgentStatus, CameraFrameHeader, Imu, Odometry, RobotState

#: Every message that crosses a process boundary, in schema-file order.
MESSAGES: tuple[type[Contract], ...] = (
    Odometry, Imu, RobotState, CameraFrameHeader, AgentStatus, SyncedPacket, VlmScene,
    SceneInterpretation, GeometricScene, Proposal, Decision, CommandPacket, FailureEvent,
    Health, LatencyTrace,
)

__all__ = [
    "Action",
    "AgentStatus",
    "CameraFrameHeader",
    "CommandPacket",
    "Contract",
    "Decision",
    "DecisionLabel",
    "FailureEvent",
    "FiniteFloat",
    "FrameDecodeError",
    "FrameRef",
    "GeometricScene",
    "GoalCue",
    "GoalRegion",
    "Health",
    "ImageRegion",
    "Imu",
    "InflationTerms",
    "LatencyTrace",
    "MESSAGES",
    "ObjectLabel",
    "Obstacle",
    "Odometry",
    "Polygon",
    "Pose",
    "Proposal",
    "RobotConstraints",
    "RobotState",
    "SceneInterpretation",
    "SceneObject",
    "Sigma",
    "StepSet",
    "StreamStamp",
    "StrictInt",
    "SyncedPacket",
    "SyncedRobotState",
    "VelocityCommand",
    "Verdict",
    "VlmScene",
    "WorldLayers",
    "ZERO_VELOCITY",
    "decode_frame",
    "encode_frame",
]
