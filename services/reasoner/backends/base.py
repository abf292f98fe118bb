"""Interface of a reasoner backend (the LLM, or the rule-based stand-in).

Returns raw output (JSON text or parsed object) with at least {"action": ...}; the
reasoner service validates it against `contracts.Proposal`'s vocabulary. A reasoner only
shapes the candidate set: it has no command authority.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from contracts import GeometricScene, SyncedRobotState
from shared.backend import BackendError, ModelReply

__all__ = ["BackendError", "ModelReply", "ReasonerBackend", "ReasonerContext"]


@dataclass(frozen=True)
class ReasonerContext:
    """The structured context C_k of paper eq. 7."""

    scene: GeometricScene
    robots: dict[str, SyncedRobotState]
    goals: dict[str, tuple[float, float]]


class ReasonerBackend(Protocol):
    name: str

    async def propose(self, context: ReasonerContext) -> str | dict[str, Any] | ModelReply: ...
