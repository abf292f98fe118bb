"""Interface of a scene-interpretation backend (the VLM, or a stand-in).

A backend returns the model's *raw* output (JSON text or an already-parsed object);
the scene gate validates it against `contracts.VlmScene` and the frame's geometry. A
backend never validates or repairs its own output: validation lives in one place.
"""

from __future__ import annotations

from typing import Any, Protocol

from contracts import FrameRef
from shared.backend import BackendError, ModelReply

__all__ = ["BackendError", "ModelReply", "SceneBackend"]


class SceneBackend(Protocol):
    name: str

    async def interpret(self, jpeg: bytes, frame: FrameRef) -> str | dict[str, Any] | ModelReply:
        """Raw scene description of one JPEG frame."""
        ...
