"""Messages between the server's gates, and the command packet sent to robots.

Data flow (DESIGN.md): sync → SyncedPacket (+ the synced frame) → scene →
SceneInterpretation → geometry → GeometricScene → reasoner → Proposal → reach →
Decision (per robot) → command → CommandPacket (per robot). Failures anywhere produce a
FailureEvent carrying a conservative directive; the command service turns it into HOLD/STOP
packets. Every message carries a LatencyTrace whose marks are clock readings taken
where the work happened, so per-stage latency is measured, not estimated.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Literal

from pydantic import Field, field_validator, model_validator

from contracts._base import Contract, FiniteFloat, StrictBool, StrictInt, refuse_non_finite

Point = tuple[FiniteFloat, FiniteFloat]
Ring = list[Point]


class Action(StrEnum):
    """Symbolic vocabulary of the reasoner (paper eq. 7, plus YIELD). Advisory only.

    YIELD (issue 12): this robot gives way to another whose way meets its own where they
    cannot pass; it waits clear of the other's way or backs off (reverse or sidestep
    candidates, verified by the reach gate like any other motion)."""

    PROCEED = "PROCEED"
    AVOID_AND_PROCEED = "AVOID_AND_PROCEED"
    YIELD = "YIELD"
    REPLAN = "REPLAN"
    HOLD = "HOLD"
    STOP = "STOP"


class Verdict(StrEnum):
    """Reachability verdict of paper eq. 13."""

    SAFE = "SAFE"
    REPLAN = "REPLAN"
    STOP = "STOP"


class Sigma(StrEnum):
    """Safety flag σ of the command packet (paper eq. 14)."""

    SAFE = "SAFE"
    UNSAFE = "UNSAFE"


class DecisionLabel(StrEnum):
    """Issued decision (paper Table 5). The first four move the robot, the rest do not.

    PROCEED: the nominal candidate toward the goal was verified. AVOID_AND_PROCEED: a
    candidate deviating around an obstacle was verified. TURN_LEFT / TURN_RIGHT: only a
    turning candidate was verified. WAIT: motion withheld by a gate that expects to clear
    (corridor exit, inter-robot overlap, stale or missing input). CAUTION: motion withheld
    because an inflated obstacle intersects every candidate, or a model asked for STOP.
    HOLD / STOP are directives from failure events (sync, schema, geometry, staleness).
    """

    PROCEED = "PROCEED"
    AVOID_AND_PROCEED = "AVOID_AND_PROCEED"
    TURN_LEFT = "TURN_LEFT"
    TURN_RIGHT = "TURN_RIGHT"
    WAIT = "WAIT"
    CAUTION = "CAUTION"
    HOLD = "HOLD"
    STOP = "STOP"

    @property
    def moves(self) -> bool:
        return self in _MOVING


_MOVING = frozenset(
    {DecisionLabel.PROCEED, DecisionLabel.AVOID_AND_PROCEED, DecisionLabel.TURN_LEFT,
     DecisionLabel.TURN_RIGHT}
)


def _finite_tree(value: dict[str, object]) -> dict[str, object]:
    refuse_non_finite(value)
    return value


class LatencyTrace(Contract):
    """Clock readings along one cycle's path, keyed by mark name.

    Mark names used by the services: `sensor` (oldest robot stamp in the packet),
    `sync_in` (sync received the newest stream), `sync_out`, `vlm_in`, `vlm_out`,
    `geometry_in`, `geometry_out`, `llm_in`, `llm_out`, `reach_in`, `reach_out`,
    `command_out`. Stage durations are differences of marks (see `stage_durations`).
    `model` holds what the model servers themselves reported, in seconds (Ollama's
    total/load/prompt_eval/eval durations), keyed `vlm.total`, `llm.eval`, …: the part
    of a stage's span the model took, next to the span the service measured.
    """

    schema_name = "latency_trace"
    marks: dict[str, FiniteFloat] = Field(default_factory=dict)
    model: dict[str, FiniteFloat] = Field(default_factory=dict)

    def mark(self, name: str, t: float) -> LatencyTrace:
        return LatencyTrace(marks={**self.marks, name: t}, model=self.model)

    def with_model(self, stage: str, durations: dict[str, float]) -> LatencyTrace:
        """This trace plus a model server's own durations for `stage` ("vlm", "llm")."""
        return LatencyTrace(marks=self.marks, model={**self.model, **{f"{stage}.{k}": v for k, v in durations.items()}})

    def merge(self, other: LatencyTrace) -> LatencyTrace:
        return LatencyTrace(marks={**other.marks, **self.marks}, model={**other.model, **self.model})

    def stage_durations(self) -> dict[str, FiniteFloat]:
        """Seconds per pipeline stage (paper eq. 16), for the marks present."""
        spans = {
            "mqtt": ("sensor", "sync_in"),
            "sync": ("sync_in", "sync_out"),
            "vlm": ("vlm_in", "vlm_out"),
            "geometry": ("geometry_in", "geometry_out"),
            "llm": ("llm_in", "llm_out"),
            "reach": ("reach_in", "reach_out"),
            "command": ("reach_out", "command_out"),
            "total": ("sensor", "command_out"),
        }
        m = self.marks
        return {k: m[b] - m[a] for k, (a, b) in spans.items() if a in m and b in m}


class Pose(Contract):
    """Planar pose with one-sigma uncertainty, world frame."""

    schema_name = "pose"
    x: FiniteFloat
    y: FiniteFloat
    theta: FiniteFloat
    sigma_xy: FiniteFloat = Field(default=0.0, ge=0.0)
    sigma_theta: FiniteFloat = Field(default=0.0, ge=0.0)


class StreamStamp(Contract):
    schema_name = "stream_stamp"
    stream: Literal["odom", "imu", "state", "camera"]
    seq: StrictInt
    stamp: FiniteFloat


class SyncedRobotState(Contract):
    """One robot's state in a packet: q = (x, y, θ) plus v (paper eq. 1).

    Each robot is admitted on its own streams (gate 1). `held` is None for an admitted
    robot (its streams satisfy eq. 2 pairwise and are fresh); otherwise it is the
    machine-readable reason the gate holds it (reason word first, e.g. `stale_input:
    newest svea/odom is 0.800s old > max_age 0.25s`), and the state is the robot's
    newest one, with the real stamps in `streams`: the reach gate holds this robot and
    treats it, for every other robot, as a set that grows with the state's age.
    """

    schema_name = "synced_robot_state"
    robot_id: str
    pose: Pose
    v: FiniteFloat
    omega: FiniteFloat
    yaw_rate: FiniteFloat
    mode: str
    streams: list[StreamStamp]
    held: str | None = None


class FrameRef(Contract):
    """Which camera frame a packet or scene refers to, and the camera robot's pose then."""

    schema_name = "frame_ref"
    robot_id: str
    camera_id: str
    seq: StrictInt
    stamp: FiniteFloat
    width: StrictInt = Field(gt=0, le=8192)
    height: StrictInt = Field(gt=0, le=8192)
    camera_pose: Pose


class SyncedPacket(Contract):
    """A snapshot of gate 1. A state packet (`pipeline/synced`) holds every configured
    robot, each admitted on its own streams (their stamps pairwise within ε_t, paper
    eq. 2, and fresh) or marked `held` with its newest state; it is published only when
    at least one robot is admitted and every robot has delivered every stream at least
    once. A frame packet (`pipeline/frame`) holds the camera robot only, its streams
    aligned to the frame's stamp."""

    schema_name = "synced_packet"
    cycle_id: StrictInt = Field(ge=0)
    stamp: FiniteFloat
    robots: dict[str, SyncedRobotState]
    frame: FrameRef | None = None
    #: Largest pairwise stamp difference within one admitted robot's streams, seconds
    #: (states of different robots may differ by more: each carries its own stamps).
    skew: FiniteFloat = Field(ge=0.0)
    trace: LatencyTrace = Field(default_factory=LatencyTrace)


# --- gate 2: the VLM's output schema -------------------------------------------------


def _box_ordered(box: tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat]) -> tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat]:
    u0, v0, u1, v1 = box
    if not (u0 < u1 and v0 < v1):
        raise ValueError(f"box must be [u_min, v_min, u_max, v_max] with min < max, got {list(box)}")
    return box


class ObjectLabel(StrEnum):
    """The closed vocabulary of detections (the enum of the schema sent to the model).

    `unknown` is an obstacle that fits no other class; any label outside this list is
    read as `unknown` (never refused, never ignored), and geometry treats `unknown` as
    the most dangerous class: dynamic at the pedestrian bound, maximum perception
    uncertainty (DESIGN rule 10).
    """

    PERSON = "person"
    ROBOT = "robot"
    CHAIR = "chair"
    CABINET = "cabinet"
    TABLE = "table"
    DOOR = "door"
    WALL = "wall"
    BOX = "box"
    UNKNOWN = "unknown"


_LABELS = {m.value for m in ObjectLabel}


def _closed_label(value: object) -> object:
    # Only text is mapped: a number or null as a label is a schema error, not "unknown".
    if isinstance(value, str):
        key = " ".join(value.strip().lower().replace("_", " ").replace("-", " ").split())
        return key if key in _LABELS else ObjectLabel.UNKNOWN.value
    return value


class SceneObject(Contract):
    """One detection s_j = (c_j, b_j, α_j) of paper eq. 3, in pixels of the frame."""

    schema_name = "scene_object"
    label: ObjectLabel
    #: Axis-aligned image box [u_min, v_min, u_max, v_max] in pixels.
    box: tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat]
    #: Model confidence in [0, 1]; null when the model gave none (treated as maximum
    #: perception uncertainty downstream, never dropped).
    confidence: FiniteFloat | None = Field(default=None, ge=0.0, le=1.0)

    _ordered = field_validator("box")(_box_ordered)
    _closed = field_validator("label", mode="before")(_closed_label)


class ImageRegion(Contract):
    """A labelled image polygon (traversable floor, or a non-traversable hazard)."""

    schema_name = "image_region"
    label: str = Field(min_length=1, max_length=48)
    polygon: list[Point] = Field(min_length=3, max_length=64)
    confidence: FiniteFloat | None = Field(default=None, ge=0.0, le=1.0)


class GoalCue(Contract):
    """A goal cue in the image: an open door, a waypoint marker."""

    schema_name = "goal_cue"
    kind: Literal["open_door", "waypoint", "marker"]
    box: tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat]
    confidence: FiniteFloat | None = Field(default=None, ge=0.0, le=1.0)

    _ordered = field_validator("box")(_box_ordered)


class VlmScene(Contract):
    """Exactly what the vision-language model must return for one frame (JSON)."""

    schema_name = "vlm_scene"
    #: Required (an answer without them is partial, not "nothing there"); empty lists
    #: are valid answers.
    objects: list[SceneObject] = Field(max_length=64)
    floor: list[ImageRegion] = Field(max_length=16)
    hazards: list[ImageRegion] = Field(max_length=16)
    goal: GoalCue | None = None
    summary: str = Field(default="", max_length=400)


class SceneInterpretation(Contract):
    """Gate 2 output: a validated VlmScene for one synced frame."""

    schema_name = "scene_interpretation"
    cycle_id: StrictInt
    frame: FrameRef
    scene: VlmScene
    backend: str
    trace: LatencyTrace = Field(default_factory=LatencyTrace)


# --- gate 3: metric sets in the world frame ------------------------------------------


class Polygon(Contract):
    """World-frame polygon: exterior ring and holes, metres (no closing vertex)."""

    schema_name = "polygon"
    exterior: Ring = Field(min_length=3)
    holes: list[Ring] = Field(default_factory=list)


class InflationTerms(Contract):
    """The terms of r_safe (paper eq. 4), metres, each from its physical source."""

    schema_name = "inflation_terms"
    r_robot: FiniteFloat = Field(ge=0.0)
    r_loc: FiniteFloat = Field(ge=0.0)
    r_perc: FiniteFloat = Field(ge=0.0)
    r_delay: FiniteFloat = Field(ge=0.0)
    r_margin: FiniteFloat = Field(ge=0.0)
    #: Possible motion of a dynamic obstacle over [t_observed, t_now + T] (rule 2).
    r_motion: FiniteFloat = Field(default=0.0, ge=0.0)

    @property
    def r_safe(self) -> float:
        return self.r_robot + self.r_loc + self.r_perc + self.r_delay + self.r_margin + self.r_motion


class Obstacle(Contract):
    """A raw footprint O_j and what its inflation is made of."""

    schema_name = "obstacle"
    obstacle_id: str
    label: str
    source: Literal["map", "perception"]
    footprint: Polygon
    dynamic: StrictBool = False
    confidence: FiniteFloat | None = None
    reprojection_error_m: FiniteFloat = Field(default=0.0, ge=0.0)
    range_m: FiniteFloat | None = None
    #: Time the obstacle was observed (frame stamp); map obstacles use the scene stamp.
    observed_at: FiniteFloat
    #: A tracked person (issue 12, shared/geometry/tracking.py): velocity estimate at
    #: `observed_at` (m/s, world frame) and a sound bound on its error (m/s), under the
    #: configured pedestrian speed and acceleration bounds. None: untracked (the motion
    #: bound alone, DESIGN rule 2).
    track_id: str | None = None
    velocity: Point | None = None
    velocity_error_mps: FiniteFloat | None = Field(default=None, ge=0.0)


class RobotConstraints(Contract):
    """Per-robot sets in centre-point space: O⁺ with this robot's r_safe, and the
    corridor eroded by this robot's footprint (footprints differ between robots)."""

    schema_name = "robot_constraints"
    robot_id: str
    inflated: dict[str, Polygon]
    terms: dict[str, InflationTerms]
    corridor: Polygon | list[Polygon] | None
    #: Advisory polyline from the robot: to the goal, or (perceived furniture alone
    #: closing the way) to the reachable free point nearest it; [] when there is none.
    candidate_path: list[Point] = Field(default_factory=list)
    #: First point on the way to the robot's goal (within the look-ahead) that no camera
    #: has observed free and the map does not declare known-free; None when the way
    #: ahead is known. The reach gate then withholds with reason `unobserved_space`.
    unobserved_ahead: Point | None = None


class WorldLayers(Contract):
    """What gate 3's world model held when the scene was built (DESIGN rule 7), so a
    reader can see why a robot was refused: observed-free floor (aged), the map's
    known-free floor, and what is remembered after leaving the view."""

    schema_name = "world_layers"
    #: Floor some camera observed free, eroded by the pedestrian bound × its age.
    observed_free: Polygon | list[Polygon] | None = None
    #: Floor the site map declares free of static objects.
    known_free: Polygon | list[Polygon] | None = None
    #: Ids (in `GeometricScene.obstacles`) of obstacles remembered from earlier frames.
    remembered_obstacles: list[str] = Field(default_factory=list)
    #: Hazard regions remembered from earlier frames (also in `GeometricScene.hazards`).
    remembered_hazards: StrictInt = Field(default=0, ge=0)
    #: Oldest observation still in memory (s), and scenes observed so far.
    oldest_observation: FiniteFloat | None = None
    observations: StrictInt = Field(default=0, ge=0)


class GoalRegion(Contract):
    schema_name = "goal_region"
    point: Point
    region: Polygon
    source: Literal["map", "perception"]


class GeometricScene(Contract):
    """Gate 3 output (paper eq. 5): {O, O⁺, C_safe, G_goal, π} in the world frame."""

    schema_name = "geometric_scene"
    cycle_id: StrictInt
    #: When the underlying frame was taken (t_observed of rule 2).
    observed_at: FiniteFloat
    #: Past this time the reach gate must not use the scene.
    expires_at: FiniteFloat
    frame: FrameRef | None
    obstacles: list[Obstacle]
    hazards: list[Polygon] = Field(default_factory=list)
    #: Traversable free space before footprint erosion.
    free_space: Polygon | list[Polygon] | None
    robots: dict[str, RobotConstraints]
    goal: GoalRegion | None = None
    #: The world model's layers (None when the world model is off).
    world: WorldLayers | None = None
    trace: LatencyTrace = Field(default_factory=LatencyTrace)


# --- reasoner ---------------------------------------------------------------------


class Proposal(Contract):
    """The reasoner's symbolic proposal d_k^LLM (paper eq. 7). No command authority."""

    schema_name = "proposal"
    cycle_id: StrictInt
    stamp: FiniteFloat
    action: Action
    per_robot: dict[str, Action] = Field(default_factory=dict)
    rationale: str = Field(default="", max_length=400)
    backend: str
    scene_cycle_id: StrictInt | None = None
    #: View requests: robot id → world point its camera should turn toward (a camera
    #: robot asked to look at a team mate's unobserved path; shapes candidates only).
    view_targets: dict[str, Point] = Field(default_factory=dict)
    trace: LatencyTrace = Field(default_factory=LatencyTrace)

    def action_for(self, robot_id: str) -> Action:
        return self.per_robot.get(robot_id, self.action)


# --- gate 4 and 5 ------------------------------------------------------------------


class VelocityCommand(Contract):
    schema_name = "velocity_command"
    v: FiniteFloat = 0.0
    omega: FiniteFloat = 0.0


ZERO_VELOCITY = VelocityCommand(v=0.0, omega=0.0)


class StepSet(Contract):
    """One 2-D time-interval set of a tube: zonotope ⟨center, generators⟩, metres."""

    schema_name = "step_set"
    t0: FiniteFloat
    t1: FiniteFloat
    center: Point
    generators: list[Point]


class Decision(Contract):
    """Gate 4 output for one robot and one cycle, with its certificate."""

    schema_name = "decision"
    cycle_id: StrictInt
    robot_id: str
    stamp: FiniteFloat
    label: DecisionLabel
    sigma: Sigma
    verdict: Verdict | None
    reason: str
    u_safe: VelocityCommand = ZERO_VELOCITY
    proposal: Action | None = None
    scene_cycle_id: StrictInt | None = None
    #: Machine-readable account of the gate's work: which predicate failed, against
    #: what, at which step and time; candidate verdicts; min clearance.
    certificate: dict[str, object] = Field(default_factory=dict)
    _finite_certificate = field_validator("certificate")(_finite_tree)
    #: The verified tube of the chosen candidate (for logs, figures and replay).
    tube: list[StepSet] = Field(default_factory=list)
    #: Oldest robot stamp the decision depends on; T_total is measured from here.
    sensor_stamp: FiniteFloat
    #: End of the execution phase of the verified tube (server clock, s): no command may
    #: be executed past this time; the tube's steps after it are the stop manoeuvre.
    verified_until: FiniteFloat | None = None
    #: The robot's own stamp (its clock) of the state this decision was computed from;
    #: the command carries it, and the robot checks eq. 15 against it on its own clock.
    t_state: FiniteFloat | None = None
    #: Latest expiry of the command on the robot's clock (verified_until mapped with the
    #: lower bound of the robot's clock offset, so the robot stops in time whatever the
    #: true offset within the bound).
    valid_until_robot: FiniteFloat | None = None
    #: Server time the recorded tube reaches standstill (end of its stop phase).
    standstill_at: FiniteFloat | None = None
    #: The scene holds a dynamic obstacle (selects the longer T_valid default).
    dynamic_scene: StrictBool = False
    risk: FiniteFloat = Field(default=0.0, ge=0.0, le=1.0)
    #: Clearance (m) from the robot's body to the nearest perceived or mapped obstacle.
    clearance_m: FiniteFloat | None = None
    trace: LatencyTrace = Field(default_factory=LatencyTrace)

    @model_validator(mode="after")
    def _authority(self) -> Decision:
        # Only a SAFE verdict may carry motion: the contract itself refuses the rest.
        if self.sigma is Sigma.SAFE and self.verdict is not Verdict.SAFE:
            raise ValueError("sigma SAFE requires verdict SAFE")
        if self.sigma is not Sigma.SAFE and (self.u_safe.v != 0.0 or self.u_safe.omega != 0.0):
            raise ValueError("a decision that is not SAFE must carry zero velocity")
        return self


class CommandPacket(Contract):
    """Robot-specific command m_{i,k} = {u_safe, d, σ, t_k, T_valid} (paper eq. 14)."""

    schema_name = "command_packet"
    robot_id: str
    seq: StrictInt = Field(ge=0)
    #: Identifies one run of the command service (it grows across restarts): the robot
    #: orders packets by (epoch, seq), so a restarted service is recognised at once.
    epoch: StrictInt = Field(default=0, ge=0)
    cycle_id: StrictInt
    #: Server time the packet was composed (the robot echoes it for clock estimation).
    t_k: FiniteFloat
    #: The robot's own stamp of the state the command was computed from (robot clock).
    #: Required for SAFE: the robot applies the command only while
    #: 0 ≤ t_robot_now − t_state ≤ T_valid (eq. 15 on one clock).
    t_state: FiniteFloat | None = None
    T_valid: FiniteFloat = Field(gt=0.0)
    u_safe: VelocityCommand
    d: DecisionLabel
    sigma: Sigma
    reason: str
    trace: LatencyTrace = Field(default_factory=LatencyTrace)
    #: Ed25519 signature by the command service over every other field (shared/signing.py),
    #: base64. Agents configured with a public key refuse packets without a valid one.
    signature: str | None = Field(default=None, max_length=128)

    @model_validator(mode="after")
    def _authority(self) -> CommandPacket:
        if self.sigma is not Sigma.SAFE and (self.u_safe.v != 0.0 or self.u_safe.omega != 0.0):
            raise ValueError("a command that is not SAFE must carry zero velocity")
        if self.sigma is Sigma.SAFE and self.t_state is None:
            raise ValueError("a SAFE command must carry t_state, the robot's stamp of its state")
        return self


Stage = Literal["sync", "scene", "geometry", "reasoner", "reach", "command", "agent", "runtime"]


class FailureEvent(Contract):
    """A gate refused its input. Carries the conservative directive it implies."""

    schema_name = "failure_event"
    stage: Stage
    reason: str
    detail: str = ""
    directive: Literal["HOLD", "STOP"] = "HOLD"
    stamp: FiniteFloat
    cycle_id: StrictInt | None = None
    #: Robots the directive applies to; empty means every robot.
    robots: list[str] = Field(default_factory=list)
    #: For scene/geometry failures: the frame stamp the failure is about.
    frame_stamp: FiniteFloat | None = None


class Health(Contract):
    """Heartbeat of a service: liveness and its rejection counters by reason."""

    schema_name = "health"
    service: str
    instance: str
    stamp: FiniteFloat
    status: Literal["starting", "ok", "degraded", "stopping", "offline"]
    counters: dict[str, StrictInt] = Field(default_factory=dict)
