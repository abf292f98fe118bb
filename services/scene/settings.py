"""Settings of gate 2 (scene interpretation)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class SceneSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: pixels: OpenCV interpreter of the rendered lab (embedded default, no model);
    #: ollama: Qwen2.5-VL through Ollama; scripted: outputs from `script` (tests, replay).
    backend: Literal["pixels", "ollama", "scripted"] = "pixels"
    ollama_host: str = "http://127.0.0.1:11434"
    ollama_model: str = "qwen2.5vl:7b"
    #: Model call budget (s); a slower answer is a failure (HOLD), never waited for.
    timeout_s: float = Field(2.0, gt=0)
    #: JSON/YAML file with a list of raw outputs for the scripted backend (cycled).
    script: Path | None = None
    #: Added model latency on the service clock (s): lets the simulated lab reproduce
    #: the paper's VLM budget (750 ms) with an instant embedded backend. 0 in deployment.
    extra_latency_s: float = Field(0.0, ge=0)
    #: Boxes and polygons may exceed the image by this many pixels before the output is
    #: called inconsistent (models round generously at the border).
    border_tolerance_px: float = Field(4.0, ge=0)
    #: Largest frame accepted, pixels (checked from the JPEG header before decoding): a
    #: larger frame is refused (`oversized_frame`), never decoded.
    max_width: int = Field(1920, gt=0)
    max_height: int = Field(1200, gt=0)
    #: A frame whose brightest pixel is at most this (0-255) is black (`black_frame`).
    black_level: float = Field(16.0, ge=0, le=255)
    #: A frame stamped further than this ahead of the gate's clock is refused (s).
    max_future_s: float = Field(0.05, ge=0)
