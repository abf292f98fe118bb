"""Scenario files of the simulated lab: what the world contains and how it behaves.

A scenario is one YAML file validated by `Scenario` (pydantic, `extra="forbid"`, so a
misspelled key is an error that names it). The four bundled files reproduce the paper's
test matrix (Table "test matrix"): `S1` office room / open-door goal, `S2` stairwell
(non-traversable open floor), `S3` corridor with a pedestrian entering, `S4` sustained
close-range human tracking. `shared/sim/scenarios/S1.yaml` is the commented example.

Conventions: world frame, z up, metres, radians (heading counter-clockwise from +x),
seconds, m/s. Points are `[x, y]`. Polygons are lists of at least three points, without
a closing vertex. Colour classes are the keys of `shared.sim.render.PALETTE`; the
pixel interpreter (services/scene/backends/pixels.py) segments by the same classes.

This module never reads the system clock, the network or anything outside the file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from shared.geometry.camera import CameraCalibration

Vec2 = tuple[float, float]

SCENARIO_DIR = Path(__file__).with_name("scenarios")

#: Bundled scenario names → file, and the paper's cycle counts at 30 Hz.
BUNDLED = ("S1", "S2", "S3", "S4")
PAPER_CYCLES = {"S1": 720, "S2": 361, "S3": 421, "S4": 451}


class ScenarioError(ValueError):
    """A scenario file is unusable. `field` is the dotted path of the offending key."""

    def __init__(self, field: str, message: str, source: str = "") -> None:
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")
        self.field = field
        self.source = source


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def _check_polygon(points: list[Vec2], what: str) -> None:
    if len(points) < 3:
        raise ValueError(f"{what} needs at least 3 points, got {len(points)}")


class Wall(_Model):
    """A wall: either a thick segment or a polygon footprint, extruded to `height`.

    Example (segment): `{segment: [[0, 0], [8, 0]], thickness: 0.12}`
    Example (polygon): `{polygon: [[0, 0], [0.2, 0], [0.2, 3], [0, 3]]}`
    """

    #: Centre line [[x0, y0], [x1, y1]] of a straight wall. Example: `[[0, 0], [8, 0]]`.
    segment: tuple[Vec2, Vec2] | None = None
    #: Wall thickness for a segment wall, metres. Example: `0.12`.
    thickness: float = Field(default=0.12, gt=0.0)
    #: Footprint polygon instead of a segment. Example: `[[0, 0], [1, 0], [1, 0.2], [0, 0.2]]`.
    polygon: list[Vec2] | None = None
    #: Height, metres. Example: `2.5`.
    height: float = Field(default=2.5, gt=0.0)
    #: Colour class. Example: `wall`.
    colour: str = "wall"

    @model_validator(mode="after")
    def _one_shape(self) -> Wall:
        if (self.segment is None) == (self.polygon is None):
            raise ValueError("give exactly one of `segment` or `polygon`")
        if self.polygon is not None:
            _check_polygon(self.polygon, "polygon")
        if self.segment is not None and math.dist(*self.segment) <= 0.0:
            raise ValueError("segment has zero length")
        return self


class Door(_Model):
    """A door in a wall gap. Open doors are passable and render as the goal-cue colour
    (`door_open`); closed doors are solid obstacles (`door_closed`).

    Example: `{name: exit, segment: [[8, 2.5], [8, 3.5]], open: true, goal: true}`
    """

    #: Name, unique in the scenario. Example: `exit`.
    name: str
    #: Opening between the two jambs, [[x0, y0], [x1, y1]]. Example: `[[8, 2.5], [8, 3.5]]`.
    segment: tuple[Vec2, Vec2]
    #: Whether the door stands open. Example: `true`.
    open: bool = True
    #: Whether this door is the goal the robots head for. Example: `true`.
    goal: bool = False
    #: Height of the opening, metres. Example: `2.0`.
    height: float = Field(default=2.0, gt=0.0)
    #: Thickness of a closed door leaf, metres. Example: `0.06`.
    thickness: float = Field(default=0.06, gt=0.0)


class FloorRegion(_Model):
    """Traversable floor (rendered in the `floor` colour).

    Example: `{name: room, polygon: [[0, 0], [8, 0], [8, 6], [0, 6]]}`
    """

    #: Name. Example: `room`.
    name: str = "floor"
    #: Floor polygon. Example: `[[0, 0], [8, 0], [8, 6], [0, 6]]`.
    polygon: list[Vec2]

    @model_validator(mode="after")
    def _poly(self) -> FloorRegion:
        _check_polygon(self.polygon, "polygon")
        return self


class Hazard(_Model):
    """Open but non-traversable floor: visually distinct, NOT an obstacle. A robot whose
    centre enters it has fallen (recorded as an event, robot frozen).

    Example: `{name: stairwell, kind: stairwell_down, polygon: [[4.5, 0], [6.5, 0], [6.5, 4], [4.5, 4]], step_depth: 0.28}`
    """

    #: Name. Example: `stairwell`.
    name: str
    #: Kind of hazard. Example: `stairwell_down`.
    kind: Literal["stairwell_down", "drop", "wet_floor"] = "stairwell_down"
    #: Region polygon on the floor plane. Example: `[[4.5, 0], [6.5, 0], [6.5, 4], [4.5, 4]]`.
    polygon: list[Vec2]
    #: Spacing of the rendered step edges (dark stripes), metres. Example: `0.28`.
    step_depth: float = Field(default=0.28, gt=0.0)
    #: Direction the steps descend toward, radians (stripes run across it). Example: `0.0`.
    descend_heading: float = 0.0

    @model_validator(mode="after")
    def _poly(self) -> Hazard:
        _check_polygon(self.polygon, "polygon")
        return self


_OBJECT_COLOUR = {"cabinet": "cabinet", "chair": "chair", "table": "table", "box": "box"}


class StaticObject(_Model):
    """Furniture modelled as an extruded rectangle (a box prism).

    Example: `{name: cabinet_1, kind: cabinet, center: [6.8, 5.5], size: [0.9, 0.45], height: 1.2, yaw: 0.0}`
    """

    #: Name. Example: `cabinet_1`.
    name: str
    #: Semantic class (also the label the interpreter must report). Example: `chair`.
    kind: Literal["cabinet", "chair", "table", "box"]
    #: Centre of the footprint, [x, y]. Example: `[5.5, 4.6]`.
    center: Vec2
    #: Footprint [length along yaw, width], metres. Example: `[0.5, 0.5]`.
    size: Vec2
    #: Height, metres. Example: `0.9`.
    height: float = Field(gt=0.0)
    #: Heading of the length axis, radians. Example: `0.3`.
    yaw: float = 0.0
    #: Colour class; defaults to the kind's own class. Example: `cabinet`.
    colour: str | None = None

    @property
    def colour_class(self) -> str:
        return self.colour or _OBJECT_COLOUR[self.kind]

    @model_validator(mode="after")
    def _size(self) -> StaticObject:
        if self.size[0] <= 0 or self.size[1] <= 0:
            raise ValueError(f"size must be positive, got {self.size}")
        return self


class LeadBehaviour(_Model):
    """Walk ahead of a robot: hold when the gap grows past `max_gap`, hurry when it
    shrinks below `min_gap` (centre-to-centre distances, metres).

    Example: `{robot: go2, min_gap: 0.8, max_gap: 1.5, hurry_speed: 0.9}`
    """

    #: Robot to stay ahead of. Example: `go2`.
    robot: str
    #: Below this gap the person walks at `hurry_speed`. Example: `0.8`.
    min_gap: float = Field(default=0.8, gt=0.0)
    #: At or above this gap the person waits. Example: `1.5`.
    max_gap: float = Field(default=1.5, gt=0.0)
    #: Speed when the robot is too close, m/s. Example: `0.9`.
    hurry_speed: float = Field(default=0.9, gt=0.0)

    @model_validator(mode="after")
    def _gaps(self) -> LeadBehaviour:
        if self.max_gap <= self.min_gap:
            raise ValueError("max_gap must exceed min_gap")
        return self


class Pedestrian(_Model):
    """A person walking a waypoint path. Absent before `start_time`; absent after the
    path ends when `leave_at_end`. Rendered as a vertical prism of the `person` colour.

    Example: `{name: p1, waypoints: [[5.5, 4.5], [5.5, 1.4], [12, 0.7]], speed: 1.0, start_time: 2.0, behaviour: reactive}`
    """

    #: Name. Example: `p1`.
    name: str
    #: Path, first point is where the person appears. Example: `[[5.5, 4.5], [5.5, 1.4]]`.
    waypoints: list[Vec2] = Field(min_length=1)
    #: Walking speed, m/s. Example: `1.0`.
    speed: float = Field(default=1.0, ge=0.0)
    #: Simulated time the person appears and starts walking, s. Example: `2.0`.
    start_time: float = Field(default=0.0, ge=0.0)
    #: `scripted`: walk regardless; `reactive`: keep walking unless a robot blocks the
    #: way (within `stop_distance`, ahead); `lead`: stay ahead of a robot (see `lead`).
    #: Example: `reactive`.
    behaviour: Literal["scripted", "reactive", "lead"] = "scripted"
    #: Reactive stop distance (centre to robot centre), metres. Example: `1.0`.
    stop_distance: float = Field(default=1.0, gt=0.0)
    #: Parameters of `behaviour: lead`. Example: `{robot: go2}`.
    lead: LeadBehaviour | None = None
    #: Walk the path back and forth forever. Example: `false`.
    loop: bool = False
    #: Disappear when the path ends. Example: `false`.
    leave_at_end: bool = False
    #: Largest acceleration of the person's body, m/s² (speeding up, slowing down and
    #: turning alike); null: speed and direction change at once along the path (not a
    #: physical person: the gate's tracking assumes a bound, 1.0 m/s² by default).
    #: Example: `1.0`.
    accel: float | None = Field(default=1.0, gt=0.0)
    #: Body radius, metres. Example: `0.25`.
    radius: float = Field(default=0.25, gt=0.0)
    #: Height, metres. Example: `1.7`.
    height: float = Field(default=1.7, gt=0.0)

    @model_validator(mode="after")
    def _lead(self) -> Pedestrian:
        if self.behaviour == "lead" and self.lead is None:
            raise ValueError("behaviour 'lead' needs a `lead` block")
        return self


class SensorNoise(_Model):
    """One-sigma noise of the robot's sensors.

    Example: `{odom_sigma_xy: 0.02, odom_sigma_theta: 0.01, odom_sigma_v: 0.01, imu_sigma_yaw_rate: 0.005, imu_sigma_accel: 0.05, odom_correlation_s: 1.0}`
    """

    #: Localisation error σ per axis (reported as sigma_xy), metres. Example: `0.02`.
    odom_sigma_xy: float = Field(default=0.02, ge=0.0)
    #: Heading error σ (reported as sigma_theta), radians. Example: `0.01`.
    odom_sigma_theta: float = Field(default=0.01, ge=0.0)
    #: Speed / yaw-rate noise on the odometry twist, m/s and rad/s. Example: `0.01`.
    odom_sigma_v: float = Field(default=0.01, ge=0.0)
    #: IMU yaw-rate noise, rad/s. Example: `0.005`.
    imu_sigma_yaw_rate: float = Field(default=0.005, ge=0.0)
    #: IMU acceleration noise, m/s². Example: `0.05`.
    imu_sigma_accel: float = Field(default=0.05, ge=0.0)
    #: Correlation time of the pose error (Ornstein-Uhlenbeck), s. Example: `1.0`.
    odom_correlation_s: float = Field(default=1.0, gt=0.0)


class Dynamics(_Model):
    """True platform dynamics (differ from the gate's unicycle). Unset fields take the
    platform defaults in `shared.sim.dynamics.PLATFORM_DEFAULTS`.

    Example: `{wheelbase: 0.32, steer_max: 0.5, tau_v: 0.15, tau_steer: 0.12}`
    """

    #: SVEA wheelbase, metres. Example: `0.32`.
    wheelbase: float | None = Field(default=None, gt=0.0)
    #: SVEA steering limit, radians. Example: `0.5`.
    steer_max: float | None = Field(default=None, gt=0.0)
    #: SVEA steering rate limit, rad/s. Example: `3.0`.
    steer_rate_max: float | None = Field(default=None, gt=0.0)
    #: Speed lag time constant, s. Example: `0.15`.
    tau_v: float | None = Field(default=None, gt=0.0)
    #: Steering (SVEA) lag time constant, s. Example: `0.12`.
    tau_steer: float | None = Field(default=None, gt=0.0)
    #: Yaw-rate (Go2) lag time constant, s. Example: `0.1`.
    tau_omega: float | None = Field(default=None, gt=0.0)
    #: Go2 lateral slip velocity σ, m/s (clipped at 2.5σ). Example: `0.015`.
    slip_sigma: float | None = Field(default=None, ge=0.0)
    #: Forward speed disturbance σ, m/s (clipped at 2.5σ). Example: `0.01`.
    speed_sigma: float | None = Field(default=None, ge=0.0)
    #: Yaw-rate disturbance σ, rad/s (clipped at 2.5σ). Example: `0.01`.
    yaw_sigma: float | None = Field(default=None, ge=0.0)


class StartPose(_Model):
    """Example: `{x: 3.5, y: 3.6, theta: 0.0}`"""

    x: float
    y: float
    theta: float = 0.0


class RobotSpec(_Model):
    """One robot of the team.

    Example: `{id: go2, platform: go2, start: {x: 3.5, y: 3.6, theta: 0}, goal: [8.6, 3.0], camera: true, footprint_radius: 0.35, v_max: 0.6, omega_max: 1.0}`
    """

    #: Robot id (also its MQTT id). Example: `go2`.
    id: str = Field(min_length=1, max_length=64, pattern=r"^[a-z0-9_\-]+$")
    #: Platform; selects the true dynamics model. Example: `svea`.
    platform: Literal["go2", "svea"]
    #: Start pose. Example: `{x: 3.5, y: 2.2, theta: 0.0}`.
    start: StartPose
    #: Goal point [x, y]. Example: `[8.6, 3.0]`.
    goal: Vec2
    #: Whether the robot carries the (front) camera. Example: `true`.
    camera: bool = False
    #: Camera calibration when `camera` (defaults are the repository's defaults).
    #: Example: `{mount_xyz: [0.28, 0, 0.36], mount_ypr: [0, 0.22, 0]}`.
    calibration: CameraCalibration | None = None
    #: True footprint disc radius, metres. Example: `0.35`.
    footprint_radius: float = Field(default=0.35, gt=0.0)
    #: Speed limit of the platform, m/s. Example: `0.6`.
    v_max: float = Field(default=0.6, gt=0.0)
    #: Yaw-rate limit of the platform, rad/s. Example: `1.0`.
    omega_max: float = Field(default=1.0, gt=0.0)
    #: Overrides of the platform's true dynamics. Example: `{tau_v: 0.2}`.
    dynamics: Dynamics = Dynamics()
    #: Sensor noise; defaults to the scenario's `noise`. Example: `{odom_sigma_xy: 0.03}`.
    noise: SensorNoise | None = None
    #: Offset of the robot's clock from the server's at t = 0, seconds (the robot's
    #: agent stamps and checks everything on its own clock). Example: `0.3`.
    clock_offset_s: float = Field(default=0.0, allow_inf_nan=False)
    #: Drift of the robot's clock, parts per million (its clock runs 1 + ppm·1e-6 as
    #: fast as the server's). Example: `50`.
    clock_drift_ppm: float = Field(default=0.0, ge=-1000.0, le=1000.0)

    @property
    def camera_calibration(self) -> CameraCalibration:
        return self.calibration or CameraCalibration.model_validate({})


class Rates(_Model):
    """Publication rates of the robot agents, Hz.

    Example: `{odom: 50, imu: 100, state: 10, camera: 10}`
    """

    odom: float = Field(default=50.0, gt=0.0)
    imu: float = Field(default=100.0, gt=0.0)
    state: float = Field(default=10.0, gt=0.0)
    camera: float = Field(default=10.0, gt=0.0)


class Network(_Model):
    """Link model between robots and the broker (applied per message by the runner,
    see `shared.sim.network.Link`).

    Example: `{delay_mean_s: 0.008, jitter_s: 0.003, drop_probability: 0.002}`
    """

    #: Mean one-way delay, s. Example: `0.008`.
    delay_mean_s: float = Field(default=0.008, ge=0.0)
    #: Delay standard deviation (truncated at 0), s. Example: `0.003`.
    jitter_s: float = Field(default=0.003, ge=0.0)
    #: Probability that one message is lost. Example: `0.002`.
    drop_probability: float = Field(default=0.002, ge=0.0, le=1.0)


class Rendering(_Model):
    """Camera image synthesis options.

    Example: `{jpeg_quality: 80, pixel_noise_sigma: 3.0, blur_sigma: 0.7}`
    """

    #: JPEG quality (cv2.IMWRITE_JPEG_QUALITY). Example: `80`.
    jpeg_quality: int = Field(default=80, ge=10, le=100)
    #: Additive Gaussian pixel noise σ, grey levels. Example: `3.0`.
    pixel_noise_sigma: float = Field(default=3.0, ge=0.0)
    #: Gaussian blur σ, pixels (0 disables). Example: `0.7`.
    blur_sigma: float = Field(default=0.7, ge=0.0)


class SiteMapSpec(_Model):
    """What the site map given to the gate declares (DESIGN rule 7). The scenario's
    `floor`, `objects` and `hazards` are the true world (rendering, ground truth); this
    section is what the gate is told. Without it the gate knows the walls only, and no
    floor is free until a camera has observed it.

    Example: `{known_free: [[[0, 0], [8, 0], [8, 6], [0, 6]]], known_objects: all, known_hazards: [stairwell]}`
    """

    #: Give the gate the scenario's walls (and closed doors). Example: `true`.
    walls: bool = True
    #: Polygons the map declares free of static objects (trusted for furniture and
    #: hazards, not for people). Example: `[[[0, 0], [8, 0], [8, 6], [0, 6]]]`.
    known_free: list[list[Vec2]] = Field(default_factory=list)
    #: Names of `objects` the map knows (their true footprints), or `all`. Example: `[cabinet_1]`.
    known_objects: list[str] | Literal["all"] = Field(default_factory=list)
    #: Names of `hazards` the map knows, or `all`. Example: `[stairwell]`.
    known_hazards: list[str] | Literal["all"] = Field(default_factory=list)
    #: The site rule for people (`geometry.conversion.world_model.known_free_clears_people`):
    #: true declares that nobody stands or steps unseen into `known_free` (the trial
    #: protocol keeps people off it or in the camera's view), so that floor is free of
    #: people too. Default false: only floor a camera observed, eroded by the occlusion
    #: rule, is free of people. Example: `true`.
    known_free_clears_people: bool = False

    @model_validator(mode="after")
    def _polys(self) -> SiteMapSpec:
        for i, poly in enumerate(self.known_free):
            _check_polygon(poly, f"known_free[{i}]")
        return self


class Scenario(_Model):
    """A whole simulated-lab run. See shared/sim/scenarios/S1.yaml for an annotated file."""

    #: Short name. Example: `S1`.
    name: str
    #: What the scenario exercises. Example: `Office room, goal approach`.
    description: str = ""
    #: Decision cycles to run at `rate_hz` (paper: S1 720, S2 361, S3 421, S4 451).
    #: Example: `720`.
    cycles: int = Field(gt=0)
    #: Decision-cycle rate, Hz. Example: `30`.
    rate_hz: float = Field(default=30.0, gt=0.0)
    #: Seed of every random draw in the world (numpy Generator). Example: `1`.
    seed: int = 0
    #: Physics integration rate, Hz. Example: `200`.
    physics_hz: float = Field(default=200.0, gt=0.0)
    #: Walls. Example: `[{segment: [[0, 0], [8, 0]]}]`.
    walls: list[Wall] = Field(default_factory=list)
    #: Doors. Example: `[{name: exit, segment: [[8, 2.5], [8, 3.5]], open: true, goal: true}]`.
    doors: list[Door] = Field(default_factory=list)
    #: Traversable floor. Example: `[{name: room, polygon: [[0, 0], [8, 0], [8, 6], [0, 6]]}]`.
    floor: list[FloorRegion] = Field(min_length=1)
    #: Non-traversable open floor. Example: `[{name: stairwell, polygon: [...]}]`.
    hazards: list[Hazard] = Field(default_factory=list)
    #: Furniture. Example: `[{name: chair_1, kind: chair, center: [5.5, 4.6], size: [0.5, 0.5], height: 0.9}]`.
    objects: list[StaticObject] = Field(default_factory=list)
    #: People. Example: `[{name: p1, waypoints: [[5, 4], [5, 1]], speed: 1.0}]`.
    pedestrians: list[Pedestrian] = Field(default_factory=list)
    #: The site map the gate is given (default: walls only). Example: see S1.
    map: SiteMapSpec = SiteMapSpec()
    #: Robots (exactly one or more; at most one camera robot is typical). Example: see S1.
    robots: list[RobotSpec] = Field(min_length=1)
    #: Default sensor noise of every robot. Example: `{odom_sigma_xy: 0.02}`.
    noise: SensorNoise = SensorNoise()
    #: Publication rates. Example: `{odom: 50, imu: 100, state: 10, camera: 10}`.
    rates: Rates = Rates()
    #: Network model. Example: `{delay_mean_s: 0.008, jitter_s: 0.003, drop_probability: 0.002}`.
    network: Network = Network()
    #: Image synthesis. Example: `{jpeg_quality: 80}`.
    rendering: Rendering = Rendering()

    @property
    def duration_s(self) -> float:
        return self.cycles / self.rate_hz

    def robot(self, robot_id: str) -> RobotSpec:
        for r in self.robots:
            if r.id == robot_id:
                return r
        raise KeyError(robot_id)

    def noise_for(self, robot_id: str) -> SensorNoise:
        return self.robot(robot_id).noise or self.noise

    @property
    def goal_door(self) -> Door | None:
        return next((d for d in self.doors if d.goal), None)

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        ids = [r.id for r in self.robots]
        if len(set(ids)) != len(ids):
            raise ValueError(f"robots: duplicate robot id in {ids}")
        for group, items in (("doors", self.doors), ("objects", self.objects),
                             ("pedestrians", self.pedestrians), ("hazards", self.hazards)):
            names = [i.name for i in items]
            if len(set(names)) != len(names):
                raise ValueError(f"{group}: duplicate name in {names}")
        for p in self.pedestrians:
            if p.lead is not None and p.lead.robot not in ids:
                raise ValueError(f"pedestrians.{p.name}.lead.robot: unknown robot {p.lead.robot!r}")
        for key, known, items in (("known_objects", self.map.known_objects, self.objects),
                                  ("known_hazards", self.map.known_hazards, self.hazards)):
            if known != "all":
                missing = sorted(set(known) - {i.name for i in items})
                if missing:
                    raise ValueError(f"map.{key}: no such {key.split('_')[1][:-1]} {missing}")
        if sum(d.goal for d in self.doors) > 1:
            raise ValueError("doors: more than one door has goal: true")
        return self


def _field_path(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(p) for p in loc) or "<root>"


def parse_scenario(data: object, source: str = "") -> Scenario:
    """Validate an already-parsed YAML document. Raises ScenarioError naming the field."""
    if not isinstance(data, dict):
        raise ScenarioError("<root>", f"expected a mapping, got {type(data).__name__}", source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ScenarioError(_field_path(tuple(err["loc"])), err["msg"], source) from exc


def bundled_files() -> dict[str, Path]:
    """Bundled scenarios by short name: `S1`..`S4` (the paper's), `W1`..`W5` (the world
    model's: `W1_unseen_lane.yaml` is `W1`), `P1`, `C1`, `D1`, `D2` (issue 12's)."""
    return {p.stem.split("_")[0].upper(): p for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


#: The world model's scenarios (issue 8): unobserved lane, diagonal drop-off, person
#: stepping out of an occlusion shadow, unobserved doorway, person stepping from behind
#: mapped furniture into map known-free floor.
WORLD_MODEL_SCENARIOS = ("W1", "W2", "W3", "W4", "W5")
#: Inter-robot deadlock (issue 12): two robots swapping rooms through a 1.4 m doorway,
#: two robots head-on in a 2.5 m corridor.
DEADLOCK_SCENARIOS = ("D1", "D2")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load "S1".."S4", "W1".."W5", "P1", "C1", "D1", "D2" (bundled) or a YAML file path.

    Errors are `ScenarioError` with `.field` the dotted path of the first bad key, e.g.
    `robots.0.v_max: Input should be greater than 0`.
    """
    key = str(name_or_path)
    named = bundled_files()
    path = named[key.upper()] if key.upper() in named else Path(key)
    if not path.is_file():
        raise ScenarioError("<file>", f"no such scenario file or bundled name: {key!r} (bundled: {', '.join(named)})")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ScenarioError("<yaml>", str(exc), str(path)) from exc
    return parse_scenario(data, str(path))
