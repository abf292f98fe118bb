"""The team file: every robot of a deployment in one validated YAML.

One entry per robot id is one `RobotConfig` (defined here, the one robot record: the
gates verify with it) — plus what only the robot side needs: its adapter (simulated, ROS 2 over
DDS, or an external client speaking MQTT itself), its broker credentials, its
localisation uncertainty and, for the camera robot, the camera calibration file. The
settings load their `robots` from it (`team_file:` in the settings YAML, or
`REACHGATE_TEAM_FILE`); adding a robot is adding an entry::

    robots:
      go2:   {platform: go2,  camera: true, footprint_radius: 0.35, v_max: 1.0, ...}
      svea:  {platform: svea, footprint_radius: 0.32, max_curvature: 1.6, ...}
      cart:  {footprint_radius: 0.4, v_max: 0.5, v_cruise: 0.3, adapter: {kind: external},
              credentials: {username: cart, password_env: CART_MQTT_PASSWORD}}

An invalid file fails at start-up with one line per problem naming the file, the robot
and the field (`team.yaml: robots.svea.v_max: Input should be greater than 0`).
Passwords are never in the file: `password_env` names an environment variable (or
`password_file` a file) read by the robot's agent only.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from services.agent.ros2.settings import Ros2Map


class TeamFileError(ValueError):
    """A team file that cannot be used; `path` is the file, `problems` one line each."""

    def __init__(self, path: Path, problems: list[str]) -> None:
        super().__init__("\n".join(f"{path}: {p}" for p in problems))
        self.path = path
        self.problems = problems


class Localisation(BaseModel):
    """One-sigma localisation uncertainty of the robot's pose estimate (m, rad). A bridged
    robot's reported covariance never goes below it, and it stands in when the robot
    reports none (ROS's all-zero covariance): unknown is not exact."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    sigma_xy: float = Field(0.02, gt=0)
    sigma_theta: float = Field(0.01, gt=0)


class Credentials(BaseModel):
    """The robot's own broker account (mosquitto/acl gives it its own topics only)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    username: str = Field(min_length=1)
    password_env: str | None = Field(None, min_length=1)
    password_file: Path | None = None

    @model_validator(mode="after")
    def _one_source(self) -> Credentials:
        if (self.password_env is None) == (self.password_file is None):
            raise ValueError("expected exactly one of password_env or password_file")
        return self

    def password(self) -> str:
        """The password, read when the agent starts (the server never needs it)."""
        if self.password_env is not None:
            value = os.environ.get(self.password_env)
            if not value:
                raise ValueError(f"credentials.password_env: environment variable {self.password_env} is not set")
            return value
        assert self.password_file is not None
        try:
            return self.password_file.read_text().strip()
        except OSError as exc:
            raise ValueError(f"credentials.password_file: cannot read {self.password_file}: {exc}") from exc


class SimAdapter(BaseModel):
    """A simulated robot of a scenario (`reachgate agent --sim`, `reachgate up`)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: Literal["sim"] = "sim"


class ExternalAdapter(BaseModel):
    """The robot runs its own MQTT client (docs/integrators.md): no reachgate agent."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: Literal["external"] = "external"


Adapter = Annotated[SimAdapter | Ros2Map | ExternalAdapter, Field(discriminator="kind")]


class PublishRates(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    odom: float = Field(50.0, gt=0)
    imu: float = Field(100.0, gt=0)
    state: float = Field(10.0, gt=0)
    camera: float = Field(10.0, gt=0)


class StopSettings(BaseModel):
    """The platform's stop manoeuvre, as the integrator guarantees it (DESIGN rule 8).

    When the agent stops (expiry, HOLD, STOP) it commands zero at once; from then on the
    platform keeps |v| ≤ max(0, V − decel·(s − lag)⁺) (+ dv) and |ω| likewise with
    omega_decel, V and Ω its speeds when the stop began, s the time since. Every tube the
    gate verifies ends with this manoeuvre at standstill (shared/reach/stop.py). The
    defaults of the simulated platforms are checked against their true dynamics
    (tests/sim/test_stop_manoeuvre.py); a real platform must be measured.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Deceleration guaranteed after the lag, m/s².
    decel: float = Field(1.0, gt=0)
    #: Yaw deceleration guaranteed after the lag, rad/s².
    omega_decel: float = Field(1.5, gt=0)
    #: Actuator lag before the deceleration is guaranteed, s.
    lag_s: float = Field(0.2, ge=0)


#: Stop manoeuvres of the reference platforms (first-order lags of the simulated Go2
#: and SVEA with their standstill thresholds; see StopSettings).
PLATFORM_STOP: dict[str, StopSettings] = {
    "go2": StopSettings(decel=2.0, omega_decel=3.0, lag_s=0.15),
    "svea": StopSettings(decel=1.5, omega_decel=3.0, lag_s=0.2),
    "generic": StopSettings(),
}


class RobotConfig(BaseModel):
    """One robot: what the gates need to verify it with its own state and envelope."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    platform: Literal["go2", "svea", "generic"] = "generic"
    camera: bool = False
    #: Circumscribed footprint radius (m): r_robot of eq. 4, and the inter-robot body.
    footprint_radius: float = Field(0.3, gt=0)
    v_max: float = Field(1.0, gt=0)
    omega_max: float = Field(1.0, gt=0)
    #: Nominal forward speed of PROCEED candidates (m/s).
    v_cruise: float = Field(0.4, gt=0)
    #: Input tracking uncertainty: v(t) ∈ [v ± dv], ω(t) ∈ [ω ± domega].
    dv: float = Field(0.05, ge=0)
    domega: float = Field(0.05, ge=0)
    #: Disturbance rate bounds W (m/s, m/s, rad/s); paper W = diag(0.06, 0.05, 0.08).
    disturbance: tuple[float, float, float] = (0.06, 0.05, 0.08)
    #: Largest path curvature the platform can follow (1/m): Ackermann steering limit
    #: tan(δ_max)/L for a car-like robot. None: turns in place (unicycle, legged).
    max_curvature: float | None = Field(None, gt=0)
    #: Goal point in the world frame, if the robot has a navigation goal.
    goal: tuple[float, float] | None = None
    rates: PublishRates = PublishRates()
    #: Public keys (PEM files) of the command service this robot's agent accepts commands
    #: signed by; more than one during a key rotation. Empty: commands are not
    #: authenticated (development only; the agent says so at start-up).
    command_public_keys: tuple[str, ...] = ()
    #: Robot side (team file, shared/team.py): how the agent reaches the robot, its broker
    #: account, its localisation σ floor and (camera robot) its calibration file.
    adapter: Adapter = Field(default_factory=SimAdapter)
    credentials: Credentials | None = None
    localisation: Localisation = Localisation()
    camera_calibration: Path | None = None
    #: The platform's stop manoeuvre; None: the platform's default (PLATFORM_STOP).
    stop: StopSettings | None = None

    @property
    def stop_manoeuvre(self) -> StopSettings:
        return self.stop or PLATFORM_STOP[self.platform]

    @model_validator(mode="after")
    def _cruise(self) -> RobotConfig:
        if self.camera_calibration is not None and not self.camera:
            raise ValueError("camera_calibration: only the camera robot (camera: true) has a calibration")
        if isinstance(self.adapter, Ros2Map) and (self.adapter.camera is not None) != self.camera:
            raise ValueError("adapter.camera: a camera robot needs a camera topic, a camera-less robot none")
        if self.v_cruise > self.v_max:
            raise ValueError(f"v_cruise ({self.v_cruise}) must not exceed v_max ({self.v_max})")
        if min(self.disturbance) < 0:
            raise ValueError(f"disturbance: expected three non-negative rates, got {self.disturbance}")
        return self


def default_robots() -> dict[str, RobotConfig]:
    return {
        "go2": RobotConfig(platform="go2", camera=True, footprint_radius=0.35, v_max=1.0,
                           omega_max=1.0, v_cruise=0.4),
        "svea": RobotConfig(platform="svea", camera=False, footprint_radius=0.32, v_max=1.0,
                            omega_max=0.8, v_cruise=0.4, max_curvature=1.6),
    }


class _TeamFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    robots: dict[str, dict[str, Any]] = Field(min_length=1)


def load_team(path: str | Path) -> dict[str, Any]:
    """Read and validate a team file; returns {"robots": {id: RobotConfig}, "camera_file": Path | None}.

    Relative `camera_calibration` and `password_file` paths are relative to the team file.
    """
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise TeamFileError(path, [f"cannot read: {exc.strerror}"]) from exc
    except yaml.YAMLError as exc:
        raise TeamFileError(path, [f"not YAML: {exc}"]) from exc
    try:
        team = _TeamFile.model_validate(raw if raw is not None else {})
    except ValidationError as exc:
        raise TeamFileError(path, _lines(exc, ())) from exc
    robots: dict[str, Any] = {}
    problems: list[str] = []
    for rid, entry in team.robots.items():
        entry = dict(entry or {})
        for key in ("camera_calibration",):
            if isinstance(entry.get(key), str) and not Path(entry[key]).is_absolute():
                entry[key] = str(path.parent / entry[key])
        creds = entry.get("credentials")
        if isinstance(creds, dict) and isinstance(creds.get("password_file"), str) \
                and not Path(creds["password_file"]).is_absolute():
            entry["credentials"] = {**creds, "password_file": str(path.parent / creds["password_file"])}
        try:
            robots[rid] = RobotConfig.model_validate(entry)
        except ValidationError as exc:
            problems.extend(_lines(exc, ("robots", rid)))
    cams = [rid for rid, r in robots.items() if r.camera]
    if len(cams) > 1:
        problems.append(f"robots: exactly one camera robot is supported, got {cams}")
    if problems:
        raise TeamFileError(path, problems)
    cam = next((r for r in robots.values() if r.camera), None)
    return {"robots": robots, "camera_file": cam.camera_calibration if cam is not None else None}


def _lines(exc: ValidationError, prefix: tuple[str, ...]) -> list[str]:
    out = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in (*prefix, *err["loc"]))
        out.append(f"{loc}: {err['msg']}")
    return out
