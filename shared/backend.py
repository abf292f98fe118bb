"""What every model backend (scene VLM, reasoner LLM, their stand-ins) raises and returns.

A backend that cannot produce an output raises `BackendError` with a machine-readable
`reason`; the service turns it into a HOLD with that reason. A backend that can report
how long the model itself took returns a `ModelReply` (text plus the model server's own
durations) instead of bare text; the service puts those durations in the latency trace.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from shared.runtime import ServiceContext

__all__ = ["BackendError", "ModelReply", "warm_up"]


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


async def warm_up(ctx: ServiceContext, backend: Any, *, enabled: bool, timeout_s: float) -> None:
    """Load the model before the first input with the backend's own `warm_up` call, if it
    has one; a failure is reported (a FailureEvent with the backend's reason), never fatal:
    the inputs that follow then fail with the same reason, each as a HOLD."""
    warm = getattr(backend, "warm_up", None)
    if warm is None or not enabled:
        return
    t0 = ctx.clock.now()
    try:
        reply = await warm(timeout_s)
    except BackendError as exc:
        await ctx.fail(exc.reason, detail=f"warm-up: {exc.detail}")
        return
    ctx.log.info("model_warm", model=getattr(backend, "model", None), seconds=ctx.clock.now() - t0,
                 model_durations=reply.durations)
