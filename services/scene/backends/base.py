"""Interface of a scene-interpretation backend (the VLM, or a stand-in).

A backend returns the model's *raw* output (JSON text or an already-parsed object);
the scene gate validates it against `contracts.VlmScene` and the frame's geometry. A
backend never validates or repairs its own output: validation lives in one place.
"""

from __future__ import annotations

from typing import Any, Protocol

from contracts import FrameRef


class BackendError(RuntimeError):
    """The backend could not produce an output (timeout, connection, model missing)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


class SceneBackend(Protocol):
    name: str

    async def interpret(self, jpeg: bytes, frame: FrameRef) -> str | dict[str, Any]:
        """Raw scene description of one JPEG frame."""
        ...
