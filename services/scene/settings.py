"""Settings of gate 2 (scene interpretation)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from shared.ollama import OllamaOptions


class SceneSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: pixels: OpenCV interpreter of the rendered lab (embedded default, no model);
    #: ollama: Qwen2.5-VL through Ollama; scripted: outputs from `script` (tests, replay).
    backend: Literal["pixels", "ollama", "scripted"] = "pixels"
    ollama_host: str = "http://127.0.0.1:11434"
    ollama_model: str = "qwen2.5vl:7b"
    #: Model call budget (s); a slower answer is a failure (HOLD), never waited for. Each
    #: call gets less when its frame would expire sooner (geometry.conversion.scene_expiry_s).
    timeout_s: float = Field(1.2, gt=0)
    #: What the Ollama model takes per frame (s, p95, measured on the deployment's GPU at
    #: `max_in_flight`): checked at start-up against the timeout and the scene expiry.
    expected_latency_s: float = Field(0.5, gt=0)
    #: Model calls one worker keeps in flight (pipelining; Ollama needs
    #: OLLAMA_NUM_PARALLEL ≥ this). With more than one, starts are spaced by the measured
    #: latency / max_in_flight, so a fresh scene arrives that much more often.
    max_in_flight: int = Field(1, ge=1, le=8)
    #: MQTT v5 shared-subscription group of the scene workers (`$share/<group>/...`): each
    #: synced frame goes to one worker of the group.
    share_group: str = Field("scene", min_length=1, pattern=r"^[^/+#]+$")
    #: Sampling, context and residency of the Ollama model (sent with every call).
    ollama_seed: int = 0
    ollama_temperature: float = Field(0.0, ge=0)
    ollama_num_predict: int = Field(1024, gt=0)
    ollama_num_ctx: int = Field(8192, gt=0)
    ollama_keep_alive: str = "30m"
    #: Load the model with a one-token call at start-up, waiting at most this long (s).
    warm_up: bool = True
    warm_up_timeout_s: float = Field(120.0, gt=0)
    #: The model's image grid (Qwen2.5-VL: sides multiples of 28, 56² to 28²·1280 pixels);
    #: frames are resized to it client-side and answers mapped back to frame pixels.
    image_factor: int = Field(28, ge=1)
    image_min_pixels: int = Field(56 * 56, ge=1)
    image_max_pixels: int = Field(28 * 28 * 1280, ge=1)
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

    @property
    def model_latency_s(self) -> float:
        """Latency a frame's interpretation is expected to take (s): the Ollama model's
        expected latency, or the embedded backends' added latency (instant otherwise)."""
        base = self.expected_latency_s if self.backend == "ollama" else 0.0
        return base + self.extra_latency_s

    def ollama_options(self) -> OllamaOptions:
        return OllamaOptions(seed=self.ollama_seed, temperature=self.ollama_temperature,
                             num_predict=self.ollama_num_predict, num_ctx=self.ollama_num_ctx,
                             keep_alive=self.ollama_keep_alive)

    def image_bounds(self) -> dict[str, int]:
        return {"factor": self.image_factor, "min_pixels": self.image_min_pixels,
                "max_pixels": self.image_max_pixels}
