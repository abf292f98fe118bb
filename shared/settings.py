"""Deployment settings: environment (REACHGATE_*, nested with `__`) over a YAML file.

Precedence: constructor arguments > environment > YAML file named by REACHGATE_CONFIG
(or `--config`) > defaults. Every field has a default that runs the lab of the paper;
`config/reachgate.example.yaml` lists them all. Invalid values fail at start-up with the
field's path and what was expected.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, SecretStr, model_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    YamlConfigSettingsSource,
)

from services.agent.ros2.settings import Ros2Map
from services.command.settings import CommandSettings
from services.geometry.settings import GeometryServiceSettings
from services.reach.settings import ReachSettings
from services.reasoner.settings import ReasonerSettings
from services.scene.settings import SceneSettings
from services.sync.settings import SyncSettings
from shared.team import Adapter, Credentials, Localisation, SimAdapter, load_team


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


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="REACHGATE_", env_nested_delimiter="__",
                                      extra="forbid", frozen=True)

    broker_url: str = "mqtt://127.0.0.1:1883"
    mqtt_username: str | None = None
    mqtt_password: SecretStr | None = None
    #: TLS (used with an `mqtts://` broker_url): CA of the broker's certificate (None: the
    #: system store) and an optional client certificate + key.
    mqtt_ca_file: str | None = None
    mqtt_cert_file: str | None = None
    mqtt_key_file: str | None = None
    log_level: str = "info"
    log_dir: Path | None = None
    #: Largest MQTT PUBLISH packet a client sends (camera frames), bytes, fixed header,
    #: topic and properties included: the broker limits whole packets, so this must be
    #: its `max_packet_size` (mosquitto/*.conf: 2097152; a test keeps them equal).
    max_payload: int = Field(2 * 1024 * 1024, gt=0)
    #: The team file (shared/team.py): when set, `robots` (and the camera calibration,
    #: unless geometry.camera_file is set) are loaded from it.
    team_file: Path | None = None
    robots: dict[str, RobotConfig] = Field(default_factory=default_robots)
    sync: SyncSettings = SyncSettings()
    scene: SceneSettings = SceneSettings()
    geometry: GeometryServiceSettings = GeometryServiceSettings()
    reasoner: ReasonerSettings = ReasonerSettings()
    reach: ReachSettings = ReachSettings()
    command: CommandSettings = CommandSettings()

    @model_validator(mode="before")
    @classmethod
    def _team(cls, data: Any) -> Any:
        if not isinstance(data, dict) or not data.get("team_file"):
            return data
        if "robots" in data:
            raise ValueError("robots: given both inline and through team_file; keep one source")
        team = load_team(data["team_file"])
        data = {**data, "robots": team["robots"]}
        geometry = data.get("geometry")
        if team["camera_file"] is not None and (geometry is None or isinstance(geometry, dict)) \
                and not (geometry or {}).get("camera_file"):
            data["geometry"] = {**(geometry or {}), "camera_file": team["camera_file"]}
        return data

    @model_validator(mode="after")
    def _one_camera_robot(self) -> Settings:
        if not self.robots:
            raise ValueError("robots: at least one robot must be configured")
        cams = [r for r, c in self.robots.items() if c.camera]
        if len(cams) > 1:
            raise ValueError(f"robots: exactly one camera robot is supported, got {cams}")
        return self

    @model_validator(mode="after")
    def _one_k_sigma(self) -> Settings:
        # Noise budget (issue 12): one k_σ for the obstacles' placement (O⁺) and the
        # robot's own state (the tube's initial set), documented in shared/geometry/inflation.py.
        k_geo = self.geometry.conversion.inflation.k_sigma
        if k_geo != self.reach.k_sigma:
            raise ValueError(f"reach.k_sigma={self.reach.k_sigma:g} and geometry.conversion.inflation.k_sigma="
                             f"{k_geo:g}: the noise budget has one k_σ; set both to the same value")
        return self

    @model_validator(mode="after")
    def _timing_fits(self) -> Settings:
        # Valid values that cannot work together (shared.budget): refuse at start-up.
        from shared.budget import timing_conflicts

        conflicts = timing_conflicts(self)
        if conflicts:
            raise ValueError("settings do not fit together:\n  - " + "\n  - ".join(conflicts))
        return self

    @property
    def camera_robot(self) -> str | None:
        return next((r for r, c in self.robots.items() if c.camera), None)

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        sources: list[PydanticBaseSettingsSource] = [init_settings, env_settings]
        path = str(settings_cls.model_config.get("yaml_file") or os.environ.get("REACHGATE_CONFIG") or "")
        if path:
            if not Path(path).is_file():
                raise FileNotFoundError(f"REACHGATE_CONFIG: no such file {path!r}")
            sources.append(YamlConfigSettingsSource(settings_cls, yaml_file=path))
        return tuple(sources)


def load_settings(config: str | Path | None = None, **overrides: Any) -> Settings:
    """Settings from the environment and an optional YAML file (`config` wins over
    REACHGATE_CONFIG); keyword overrides win over both."""
    if config is None:
        return Settings(**overrides)
    cls = type("Settings", (Settings,), {"model_config": {**Settings.model_config, "yaml_file": str(config)}})
    return cls(**overrides)
