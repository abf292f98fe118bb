"""Deployment settings: environment (REACHGATE_*, nested with `__`) over a YAML file.

Precedence: constructor arguments > environment > YAML file named by REACHGATE_CONFIG
(or `--config`) > defaults. Every field has a default that runs the lab of the paper;
`config/reachgate.example.yaml` lists them all. Invalid values fail at start-up with the
field's path and what was expected.

The tree is assembled here, in the services package, from each gate's own settings
(`services/<gate>/settings.py`) and the robot record (`shared/team.py`). The reach
engine, geometry, the bus and the runtime never import it; the application level
(cli, process, stack, sim) does.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    YamlConfigSettingsSource,
)

from services.command.settings import CommandSettings
from services.geometry.settings import GeometryServiceSettings
from services.reach.settings import ReachSettings
from services.reasoner.settings import ReasonerSettings
from services.scene.settings import SceneSettings
from services.sync.settings import SyncSettings
from shared.model_grid import smart_resize
from shared.reach import StopManoeuvre, whole_steps
from shared.team import (
    PLATFORM_STOP,
    PublishRates,
    RobotConfig,
    StopSettings,
    default_robots,
    load_team,
)

__all__ = [
    "PLATFORM_STOP", "PROMPT_TOKENS", "PublishRates", "RobotConfig", "Settings", "StopSettings", "default_robots",
    "frame_allowance_s", "in_flight_needed", "load_settings", "longest_tube_s", "timing_conflicts",
]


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
        # Valid values that cannot work together (the latency budget below): refuse at
        # start-up.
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


# -- the latency budget ---------------------------------------------------------------
# The latency budget: model latency, timeouts, scene expiry and T_valid checked together.
#
# Each setting is valid on its own; these are the relations between them that a working
# deployment needs, checked once at start-up (`Settings` refuses a configuration that
# breaks one, naming the values and what would fit):
#
#     A  = 1/camera rate + 1/sync rate          age of the newest frame when a model call starts
#     L  = scene model latency                  scene.expected_latency_s (ollama) + extra_latency_s
#     K  = scene.max_in_flight                  calls in flight, starts spaced by L/K
#     E  = geometry.conversion.scene_expiry_s   (no tube step may end later than t_observed + E)
#     H  = the longest tube: reach.commit_s + the longest stop manoeuvre of any robot
#     P  = geometry.conversion.world_model.people_lookahead_s (erosion horizon of observed floor)
#     Ts = scene.timeout_s, Tr = reasoner.timeout_s, Tv = command.t_valid_static
#
#     L < Ts                 else every call times out
#     Ts + A + H ≤ E         else a call is still waited for when its scene can carry no tube
#     L·(1 + 1/K) + A + H ≤ E  else a scene expires before the next one replaces it: the gate
#                            holds with stale_scene for part of every model period
#     E ≤ P                  else a scene's observed-free floor would be used past the time
#                            it was eroded for (people may have walked in since)
#     Tr ≤ min(Tv, proposal_max_age_s)
#     num_ctx ≥ image tokens + num_predict + prompt    (scene backend ollama; image tokens =
#                            (W'/28)·(H'/28) on the model grid, prompt allowance PROMPT_TOKENS)
#
# The third is the one that made 27 % of decisions `stale_scene` with a 750 ms model and one
# call in flight (then with E = 1.5 s of age at decision time and H left out). Since issue
# 12, E is what the scene's sets cover (E ≤ P): it can never keep the corridor of an old
# frame for longer than the world model eroded it for.
#
# Pure functions of the settings; no I/O.

#: Tokens allowed for the scene system prompt and the user message (the prompt of
#: services/scene/backends/ollama.py is about 700).
PROMPT_TOKENS = 1024


def frame_allowance_s(settings: Settings) -> float:
    """Oldest the newest synced frame can be when a worker takes it (s)."""
    cam = settings.camera_robot
    camera_rate = settings.robots[cam].rates.camera if cam is not None else math.inf
    return 1.0 / camera_rate + 1.0 / settings.sync.rate_hz


def longest_tube_s(settings: Settings) -> float:
    """H: the longest tube the reach gate may verify (execution + the longest stop any
    configured robot needs from its limits), seconds."""
    rs = settings.reach
    if rs.commit_s is None:
        return rs.steps * rs.dt
    commit = max(1, whole_steps(rs.commit_s, rs.dt)) * rs.dt
    stops = []
    for c in settings.robots.values():
        st = c.stop_manoeuvre
        man = StopManoeuvre(decel=st.decel, omega_decel=st.omega_decel, lag=st.lag_s)
        d = man.duration(c.v_max, c.omega_max, car_like=c.max_curvature is not None)
        stops.append(whole_steps(d, rs.dt) * rs.dt)
    return commit + max(stops, default=0.0)


def in_flight_needed(latency_s: float, expiry_s: float, allowance_s: float) -> int | None:
    """Fewest calls in flight with L·(1 + 1/K) + A ≤ E, or None when no K can do it."""
    room = expiry_s - allowance_s - latency_s
    if latency_s <= 0:
        return 1
    if room <= 0:
        return None
    return max(1, math.ceil(latency_s / room - 1e-9))


def timing_conflicts(settings: Settings) -> list[str]:
    """Every broken relation of the budget, as a sentence naming the values and a fit."""
    sc, rs = settings.scene, settings.reasoner
    E = settings.geometry.conversion.scene_expiry_s
    PL = settings.geometry.conversion.world_model.people_lookahead_s
    Tv = settings.command.t_valid_static
    P = settings.reach.proposal_max_age_s
    A = frame_allowance_s(settings)
    H = longest_tube_s(settings)
    L, K, Ts = sc.model_latency_s, sc.max_in_flight, sc.timeout_s
    out: list[str] = []
    if not E <= PL:
        out.append(f"geometry.conversion.scene_expiry_s={E:g} exceeds geometry.conversion.world_model."
                   f"people_lookahead_s={PL:g}: observed-free floor would carry tubes past the time it was "
                   f"eroded for; fits: scene_expiry_s ≤ {PL:g}")
    if settings.camera_robot is None:
        return out + _reasoner_conflicts(rs.timeout_s, Tv, P)
    usable = E - H  # the oldest a scene may be when a tube starts
    if L > 0 and not Ts > L:
        out.append(f"scene.timeout_s={Ts:g} is not above the scene model latency {L:g} s "
                   f"(scene.expected_latency_s + extra_latency_s): every call would time out; "
                   f"fits: timeout_s between {L:g} and {usable - A:.3g}")
    if not Ts + A <= usable:
        out.append(f"scene.timeout_s={Ts:g} plus the frame age {A:.3g} s exceeds what a scene can carry: "
                   f"geometry.conversion.scene_expiry_s={E:g} less the longest tube {H:.3g} s; "
                   f"a reply that late describes a scene no tube may use; fits: scene.timeout_s ≤ {usable - A:.3g}")
    if L > 0 and not usable >= L * (1.0 + 1.0 / K) + A:
        need = in_flight_needed(L, usable, A)
        l_max = (usable - A) / (1.0 + 1.0 / K)
        fit = (f"scene.max_in_flight ≥ {need} (and OLLAMA_NUM_PARALLEL ≥ {need}), or a model latency ≤ {l_max:.3g} s"
               if need is not None and need <= 8 else f"a model latency ≤ {l_max:.3g} s")
        out.append(f"scene model latency {L:g} s with scene.max_in_flight={K}: a scene is up to "
                   f"{L * (1.0 + 1.0 / K) + A:.3g} s old before the next replaces it, over "
                   f"geometry.conversion.scene_expiry_s={E:g} less the longest tube {H:.3g} s (the gate "
                   f"would hold with stale_scene in every model period); fits: {fit}")
    if sc.backend == "ollama":
        cal = settings.geometry.camera
        w, h = smart_resize(cal.width, cal.height, **sc.image_bounds())
        image_tokens = (w // sc.image_factor) * (h // sc.image_factor)
        need_ctx = image_tokens + sc.ollama_num_predict + PROMPT_TOKENS
        if sc.ollama_num_ctx < need_ctx:
            out.append(f"scene.ollama_num_ctx={sc.ollama_num_ctx} cannot hold a {w}x{h} image ({image_tokens} "
                       f"tokens) + scene.ollama_num_predict={sc.ollama_num_predict} + the prompt "
                       f"(~{PROMPT_TOKENS}); fits: ollama_num_ctx ≥ {need_ctx}")
    return out + _reasoner_conflicts(rs.timeout_s, Tv, P)


def _reasoner_conflicts(Tr: float, Tv: float, P: float) -> list[str]:
    if Tr <= min(Tv, P):
        return []
    return [f"reasoner.timeout_s={Tr:g} exceeds min(command.t_valid_static={Tv:g}, "
            f"reach.proposal_max_age_s={P:g}): a proposal that late is no longer used; "
            f"fits: reasoner.timeout_s ≤ {min(Tv, P):g}"]
