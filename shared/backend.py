"""What every model backend (scene VLM, reasoner LLM, their stand-ins) raises and returns.

A backend that cannot produce an output raises `BackendError` with a machine-readable
`reason`; the service turns it into a HOLD with that reason. A backend that can report
how long the model itself took returns a `ModelReply` (text plus the model server's own
durations) instead of bare text; the service puts those durations in the latency trace.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["BackendError", "ModelReply"]


class BackendError(RuntimeError):
    """The backend could not produce an output (timeout, connection, model missing)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class ModelReply:
    """The model's raw text and the durations its server reported, in seconds
    (`total`, `load`, `prompt_eval`, `eval`; only those the server sent)."""

    text: str
    durations: dict[str, float] = field(default_factory=dict)
