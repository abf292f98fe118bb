"""Settings of gate 3 (semantic-to-geometric conversion)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from shared.geometry.camera import CameraCalibration, load_calibration
from shared.geometry.convert import GeometrySettings, MapPrior


class GeometryServiceSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Calibration of the camera robot's camera (K, distortion, T_cam), inline …
    camera: CameraCalibration = Field(default_factory=CameraCalibration)
    #: … or from a YAML file (config/cameras/go2_front.yaml); the file wins.
    camera_file: Path | None = None
    #: The static map: known obstacles, workspace corridor, hazards, goal. It stays as the
    #: prior once perception runs; perception-derived sets are merged with it.
    map: MapPrior = Field(default_factory=MapPrior)
    conversion: GeometrySettings = Field(default_factory=GeometrySettings)
    #: Publish map-only scenes when no perception arrives. None: only when no robot has a
    #: camera (with a camera robot, missing perception must HOLD, never fall back to the map).
    map_only: bool | None = None
    #: Rate of map-only scenes (Hz).
    map_rate_hz: float = Field(5.0, gt=0)

    @model_validator(mode="after")
    def _load_camera(self) -> GeometryServiceSettings:
        if self.camera_file is not None:
            object.__setattr__(self, "camera", load_calibration(self.camera_file))
        return self
